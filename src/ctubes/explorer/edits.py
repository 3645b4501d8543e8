"""The page's edits: small pure functions from a :class:`ctubes.design.model.Design` to the edited Design.

Each control calls one of them; every value is range-checked before anything of its size is
allocated (:func:`ctubes.explorer.design.check_limit`). The stage controls (weights, term
arguments, iterations, the stage dropdown) edit a :class:`ctubes.explorer.design.Page`, since the
stage they change is the one the page's view selects. :func:`edit` applies named changes
(``edit(d, radius=0.4, theta=10)``), as :meth:`ctubes.explorer.state.ExplorerState.apply` does.

>>> from ctubes.explorer.design import Page, example_design
>>> d = with_sides(example_design("trefoil", K=12, M=100), 5)
>>> Page(with_K(d, 20)).K, Page(d).N, Page(edit(d, radius=0.5)).radius
(20, 5, 0.5)
"""

from __future__ import annotations

import dataclasses
import math
from types import MappingProxyType

import numpy as np

from ctubes.design.model import ConeNet, Design, StageSpec, SymmetrySpec, TermSpec, freeze
from ctubes.errors import InvalidInputError
from ctubes.explorer.design import (
    APEX_MODES,
    LIMITS,
    NORMAL_MODES,
    SYMMETRIES,
    Page,
    PageView,
    check_limit,
    number_value,
    resample_along,
    resample_control_points,
    stage_index,
)

__all__ = [
    "edit", "select_stage", "with_apex", "with_apex_mode", "with_apex_value", "with_control_points", "with_K",
    "with_M", "with_max_iterations", "with_normal_mode", "with_plane_normals", "with_radius", "with_sides",
    "with_symmetry", "with_symmetry_order", "with_symmetry_vector", "with_term_args", "with_theta", "with_tube_params",
    "with_weight", "with_weights",
]


def _with_state(d: Design, **arrays) -> Design:
    """``d`` with ``state`` entries set (None removes one); the other entries are already frozen."""
    state = dict(d.state or {})
    for key, value in arrays.items():
        if value is None:
            state.pop(key, None)
        else:
            state[key] = freeze(np.asarray(value, dtype=float))
    return dataclasses.replace(d, state=MappingProxyType(state) if state else None)


def with_control_points(d: Design, control_points) -> Design:
    """New control points ``(K, 3)`` (a drag, an optimization step)."""
    Q = np.asarray(control_points, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != 3 or not np.isfinite(Q).all():
        raise InvalidInputError(f"control_points: expected finite points of shape (K, 3), received shape {Q.shape}")
    check_limit("K", len(Q), 3 if d.directrix.closed else 2)
    return dataclasses.replace(d, directrix=dataclasses.replace(d.directrix, points=freeze(Q), K=len(Q)))


def with_K(d: Design, K) -> Design:
    """Change the number of control points, keeping the curve's shape (K is range-checked first)."""
    K = check_limit("K", K, 3 if d.directrix.closed else 2)
    return with_control_points(d, resample_control_points(Page(d).control_points, d.directrix.closed, K))


def with_M(d: Design, M) -> Design:
    """Change the number of samples, resampling a custom apex and custom normals."""
    M = check_limit("M", M)
    p = Page(d)
    d = _with_state(d, apex=resample_along(p.apex, M), plane_normals=resample_along(p.plane_normals, M))
    return dataclasses.replace(d, directrix=dataclasses.replace(d.directrix, M=M))


def with_sides(d: Design, sides) -> Design:
    """Change the ``sides`` control: a regular polygon (2 gives a segment, one strip), or a new hollow-beam
    preset for a preset line network.

    Raises
    ------
    InvalidInputError
        For a line network given by points and edges, or a double cone-net (their N is fixed by the design).
    """
    sides = check_limit("sides", sides)
    p, g = Page(d), d.generatrix
    if p.network_preset:
        if sides < 3:
            raise InvalidInputError(f"sides: a hollow beam needs at least 3 sides, received {sides}")
        return dataclasses.replace(d, generatrix=dataclasses.replace(g, sides=sides))
    if p.kind == "line_network":
        raise InvalidInputError(f"sides: this line-network generatrix is given by points and edges, it has no "
                                f"sides to change (received {sides})")
    if p.kind == "cone_net":
        raise InvalidInputError(f"sides: a double cone-net has one generatrix vertex per apex (N = {p.N}); change "
                                f"[cone_net] apices in the design file instead (received {sides})")
    r = p.radius
    if sides == 2:
        new = dataclasses.replace(g, kind="polygon", points=((r, 0.0), (-r, 0.0)), closed=False)
    else:
        new = dataclasses.replace(g, kind="regular", sides=sides, circumradius=r, points=None, closed=True)
    return _with_state(dataclasses.replace(d, generatrix=new), plane_normals=_normals_for(p, sides))


def _normals_for(p: Page, N: int):
    """Custom normals for ``N`` generatrix vertices: per-vertex ones of another N become per-plane ones."""
    P = p.plane_normals
    if P is None or P.ndim == 2 or P.shape[1] == N:
        return P
    return P[:, 0]


def with_radius(d: Design, radius) -> Design:
    """Scale the generatrix so that :attr:`ctubes.explorer.design.Page.radius` is ``radius``."""
    r = number_value(radius, "radius")
    lo, hi = LIMITS["radius"]
    if not (math.isfinite(r) and lo <= r <= hi):
        raise InvalidInputError(f"radius: expected a number in [{lo:g}, {hi:g}], received {radius!r}")
    p, g = Page(d), d.generatrix
    k = r / p.radius
    if d.cone_net is not None:
        return dataclasses.replace(d, cone_net=ConeNet(apices=d.cone_net.apices,
                                                       lengths=freeze(p.cone_net_lengths() * k)))
    if g.kind == "regular":
        return dataclasses.replace(d, generatrix=dataclasses.replace(g, circumradius=r))
    if g.kind == "line_network" and g.preset:
        return dataclasses.replace(d, generatrix=dataclasses.replace(g, outer=g.outer * k, inner=g.inner * k))
    return dataclasses.replace(d, generatrix=dataclasses.replace(g, points=freeze(np.asarray(g.points) * k)))


def with_theta(d: Design, theta) -> Design:
    """Rotate the generatrix about the first edge, ``theta`` degrees."""
    t = number_value(theta, "theta")
    if not math.isfinite(t):
        raise InvalidInputError(f"theta: expected a finite angle in degrees, received {theta!r}")
    return dataclasses.replace(d, generatrix=dataclasses.replace(d.generatrix, theta=t))


def with_apex(d: Design, apex) -> Design:
    """A custom apex ``(M,)`` (None: none)."""
    if apex is not None and np.shape(apex) != (d.directrix.M,):
        raise InvalidInputError(f"apex: custom apex mode needs an array of shape ({d.directrix.M},), received "
                                f"{np.shape(apex)}")
    return _with_state(d, apex=apex)


def with_apex_value(d: Design, value) -> Design:
    """A constant apex ``a_j = value`` (a custom apex is dropped)."""
    v = number_value(value, "apex_value")
    lo, hi = LIMITS["apex_value"]
    if not (math.isfinite(v) and lo <= v <= hi):
        raise InvalidInputError(f"apex_value: expected a number in [{lo:g}, {hi:g}], received {value!r}")
    return _with_state(dataclasses.replace(d, tube=dataclasses.replace(d.tube, apex=v)), apex=None)


def with_apex_mode(d: Design, mode: str, value: float | None = None) -> Design:
    """``"ones"`` (an M-tube), ``"constant"`` (``value``, default the current one) or ``"custom"`` (needs the
    Design's custom apex)."""
    if mode not in APEX_MODES:
        raise InvalidInputError(f"apex_mode: expected one of {APEX_MODES}, received {mode!r}")
    p = Page(d)
    if mode == "custom":
        if p.apex is None:
            raise InvalidInputError(f"apex: custom apex mode needs an array of shape ({p.M},), received None")
        return d
    if mode == "ones":
        return with_apex_value(d, 1.0)
    return with_apex_value(d, p.apex_value if value is None else value)


def with_plane_normals(d: Design, normals) -> Design:
    """Custom plane normals ``(M, 3)`` or ``(M, N, 3)`` (None: the bisectors)."""
    p = Page(d)
    if normals is not None and np.shape(normals) not in {(p.M, 3), (p.M, p.N, 3)}:
        raise InvalidInputError(f"plane_normals: custom normal mode needs shape ({p.M}, 3) or ({p.M}, {p.N}, 3), "
                                f"received {np.shape(normals)}")
    if normals is not None and p.kind == "cone_net":
        raise InvalidInputError("normal_mode: a double cone-net takes its planes from the apices (expected "
                                "'bisector'), received 'custom'")
    return _with_state(d, plane_normals=normals)


def with_normal_mode(d: Design, mode: str) -> Design:
    """``"bisector"`` drops custom normals; ``"custom"`` needs them."""
    if mode not in NORMAL_MODES:
        raise InvalidInputError(f"normal_mode: expected one of {NORMAL_MODES}, received {mode!r}")
    p = Page(d)
    if mode == "bisector":
        return with_plane_normals(d, None)
    if p.plane_normals is None:
        raise InvalidInputError(f"plane_normals: custom normal mode needs shape ({p.M}, 3) or ({p.M}, {p.N}, 3), "
                                f"received None")
    return d


def with_symmetry(d: Design, kind: str, order: int | None = None) -> Design:
    """``"none"``, ``"rotation"`` (of ``order``, default the current one or 3) or ``"mirror"``."""
    if kind not in SYMMETRIES:
        raise InvalidInputError(f"symmetry: expected one of {SYMMETRIES}, received {kind!r}")
    if kind == "none":
        return dataclasses.replace(d, symmetry=None)
    s = d.symmetry or SymmetrySpec(order=3)
    order = check_limit("symmetry_order", Page(d).symmetry_order if order is None else order)
    return dataclasses.replace(d, symmetry=dataclasses.replace(s, kind=kind, order=order if kind == "rotation"
                                                               else s.order))


def with_symmetry_order(d: Design, order) -> Design:
    """The rotation's order (kept, unused, by a mirror; a design without symmetry has no order to change)."""
    order = check_limit("symmetry_order", order)
    return d if d.symmetry is None else dataclasses.replace(d, symmetry=dataclasses.replace(d.symmetry, order=order))


def with_symmetry_vector(d: Design, name: str, value) -> Design:
    """``symmetry_axis``, ``symmetry_center`` or ``mirror_normal``: a finite 3-vector (non-zero but the centre)."""
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.isfinite(v).all() or (name != "symmetry_center" and not np.any(v)):
        raise InvalidInputError(f"{name}: expected a finite 3-vector{'' if name == 'symmetry_center' else ' != 0'}"
                                f", received {value!r}")
    key = {"symmetry_axis": "axis", "symmetry_center": "center", "mirror_normal": "plane_normal"}[name]
    s = d.symmetry or SymmetrySpec(kind="rotation", order=3)
    return dataclasses.replace(d, symmetry=dataclasses.replace(s, **{key: tuple(float(x) for x in v)}))


# -- the stage controls (they edit the stage the view selects) ---------------------------------------
def _with_spec(page: Page, **changes) -> Page:
    n = stage_index(page.design, page.stage)
    if n is None:
        raise InvalidInputError(f"stage: the design has no stage {page.stage!r}")
    return dataclasses.replace(page, design=page.design.replace_stage(n, **changes))


def with_weight(page: Page, term: str, weight) -> Page:
    """Set one term's weight in the stage: a term of weight 0 leaves the stage (its arguments stay drafts)."""
    w = weight if isinstance(weight, int | float) and not isinstance(weight, bool) else None
    if w is None or not math.isfinite(w) or w < 0:
        raise InvalidInputError(f"weights[{term!r}]: expected a finite weight >= 0, received {weight!r}")
    spec = page.stage_spec
    args = page.term_args.get(term, {})
    terms = [t for t in spec.terms if t.name != term]
    drafts = dict(page.view.term_args)
    if w > 0:
        old = next((n for n, t in enumerate(spec.terms) if t.name == term), len(terms))
        terms.insert(old, TermSpec(term, float(w), freeze(args)))
    elif args:
        drafts[term] = args
    page = dataclasses.replace(page, view=PageView(page.stage, drafts))
    return _with_spec(page, terms=tuple(terms))


def with_weights(page: Page, weights: dict) -> Page:
    """Set several weights (``{term: weight}``)."""
    for term, w in weights.items():
        page = with_weight(page, term, w)
    return page


def with_term_args(page: Page, term: str, args: dict) -> Page:
    """The "<term> args" box: the draft, and the stage term's arguments when the term is in the stage."""
    if not isinstance(args, dict):
        raise InvalidInputError(f"term_args[{term!r}]: expected a table of arguments, received {args!r}")
    page = dataclasses.replace(page, view=PageView(page.stage, {**page.view.term_args, term: args}))
    spec = page.stage_spec
    if spec is None or term not in spec.weights():
        return page
    terms = tuple(dataclasses.replace(t, args=freeze(args)) if t.name == term else t for t in spec.terms)
    return _with_spec(page, terms=terms)


def with_max_iterations(page: Page, n) -> Page:
    """The stage's L-BFGS iteration limit."""
    return _with_spec(page, max_iterations=check_limit("max_iterations", n))


def select_stage(page: Page, name: str, base: Design | None, defaults: dict, boxes=()) -> Page:
    """Select stage ``name``: the file's stages as read, plus a preset stage the file lacks, with ``name``'s
    weights, arguments and iterations (a preset keeps the page's iteration limit).

    ``defaults`` are working arguments for the terms with an args box (``boxes``):
    :func:`ctubes.explorer.stages.default_term_args`.
    """
    from ctubes.explorer.stages import stage_spec

    variables, weights, args, iterations = stage_spec(base, page.kind, name)
    drafts = {t: {**defaults.get(t, {}), **args.get(t, {})} for t in boxes}
    stages = list(base.stages) if base is not None else []
    n = next((i for i, s in enumerate(stages) if (s.name or f"stage-{i + 1}") == name), None)
    iterations = int(iterations if iterations is not None else page.max_iterations)
    terms = tuple(TermSpec(t, float(w), freeze({**args.get(t, {}), **drafts.get(t, {})}))
                  for t, w in weights.items() if w > 0)
    if n is None:
        stages.append(StageSpec(name=name, variables=tuple(variables), terms=terms, max_iterations=iterations))
    else:
        stages[n] = dataclasses.replace(stages[n], terms=terms, max_iterations=iterations)
    return Page(page.design.replace(stages=stages), PageView(name, drafts))


#: :func:`edit`'s changes in the order they apply (arrays before the modes that need them).
_DESIGN_EDITS = {
    "control_points": with_control_points, "K": with_K, "M": with_M, "apex": with_apex,
    "plane_normals": with_plane_normals, "apex_value": with_apex_value, "apex_mode": with_apex_mode,
    "normal_mode": with_normal_mode, "sides": with_sides, "radius": with_radius, "theta": with_theta,
    "symmetry": with_symmetry, "symmetry_order": with_symmetry_order,
    "symmetry_axis": lambda d, v: with_symmetry_vector(d, "symmetry_axis", v),
    "symmetry_center": lambda d, v: with_symmetry_vector(d, "symmetry_center", v),
    "mirror_normal": lambda d, v: with_symmetry_vector(d, "mirror_normal", v),
    "name": lambda d, v: d.replace(name=str(v)),
}
_PAGE_EDITS = {
    "weights": with_weights, "max_iterations": with_max_iterations,
    "term_args": lambda p, v: _all_term_args(p, v),
}


def _all_term_args(page: Page, args: dict) -> Page:
    for term, a in args.items():
        page = with_term_args(page, term, a)
    return page


def edit(target, **changes):
    """``target`` (a Design or a Page) with named changes applied (``radius``, ``theta``, ``K``, ...; a Page
    also takes ``weights``, ``term_args`` and ``max_iterations``).

    >>> from ctubes.explorer.design import example_design
    >>> edit(example_design("circle", K=8, M=40), radius=-1.0)
    Traceback (most recent call last):
    ...
    ctubes.errors.InvalidInputError: radius: expected a number in [1e-06, 1e+06], received -1.0
    """
    unknown = set(changes) - set(_DESIGN_EDITS) - set(_PAGE_EDITS)
    if unknown:
        raise InvalidInputError(f"edit: unknown control(s) {sorted(unknown)}; expected some of "
                                f"{sorted({*_DESIGN_EDITS, *_PAGE_EDITS})}")
    page = target if isinstance(target, Page) else None
    d = target.design if page is not None else target
    for key, fn in _DESIGN_EDITS.items():
        if key in changes:
            d = fn(d, changes[key])
    if page is None:
        if set(changes) & set(_PAGE_EDITS):
            raise InvalidInputError(f"edit: {sorted(set(changes) & set(_PAGE_EDITS))} change the page's stage; "
                                    f"edit a Page")
        return d
    page = dataclasses.replace(page, design=d)
    for key, fn in _PAGE_EDITS.items():
        if key in changes:
            page = fn(page, changes[key])
    return page


def with_tube_params(d: Design, params) -> Design:
    """The Design of optimized ``params`` (a :class:`ctubes.optimize.TubeParams`): control points, rotation,
    custom normals and apex; ``scale`` is folded into the generatrix size."""
    d = with_control_points(d, params.control_points)
    d = dataclasses.replace(d, generatrix=dataclasses.replace(d.generatrix, theta=float(np.degrees(params.theta))))
    if float(params.scale) != 1.0:
        d = with_radius(d, Page(d).radius * float(params.scale))
    if params.plane_normals is not None:
        d = with_plane_normals(d, np.asarray(params.plane_normals, dtype=float))
    if params.apex is not None:
        d = with_apex(d, np.asarray(params.apex, dtype=float))
    return d
