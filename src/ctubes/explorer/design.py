"""The explorer's state is a :class:`ctubes.design.model.Design`; this module reads the page's values from it.

The page shows, optimizes and saves one typed, immutable Design (the model the TOML loader
builds). :func:`page_design` puts a loaded Design into the page's normal form, where every
control has one place: the control points are ``directrix.points`` (``K = len(points)``), the
generatrix is its section with the scale folded in (a regular polygon, profile ``points``, a
line-network graph or a ``[cone_net]``), ``theta`` is ``generatrix.theta`` (degrees), a constant
apex is ``tube.apex`` and custom arrays (an optimized apex, custom plane normals) are ``state``,
which is what a lock file stores. The page's settings that are no part of a design file (the
selected stage, the drafts in the "<term> args" boxes) are a tiny :class:`PageView`.
:class:`Page` pairs the two and reads every value a control shows; edits are the pure functions
of :mod:`ctubes.explorer.edits`.

>>> d = example_design("trefoil", K=12, M=100)
>>> p = Page(d)
>>> p.K, p.M, p.closed, p.kind, p.directrix().shape
(12, 100, True, 'tube', (100, 3))
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ctubes.core.curves import CURVES
from ctubes.core.spline import sampling_matrix
from ctubes.design.model import Design, Directrix, StageSpec, TubeInit, freeze, thaw
from ctubes.errors import InvalidInputError, TubeNetworkDesignError

__all__ = [
    "APEX_MODES", "check_design", "check_limit", "example_design", "KINDS", "LIMITS", "NORMAL_MODES", "number_value",
    "Page", "page_design", "PageView", "profile_radius", "resample_along", "resample_control_points",
    "stage_index", "SYMMETRIES", "TubeNetworkDesignError",
]

KINDS = ("tube", "line_network", "cone_net")
APEX_MODES = ("ones", "constant", "custom")
NORMAL_MODES = ("bisector", "custom")
SYMMETRIES = ("none", "rotation", "mirror")
#: Limits the page enforces; a value outside raises :class:`InvalidInputError` naming the field.
LIMITS = {
    "M": (8, 5000),
    "K": (3, 200),
    "sides": (2, 24),
    "radius": (1e-6, 1e6),
    "apex_value": (-10.0, 10.0),
    "symmetry_order": (2, 24),
    "max_iterations": (0, 1_000_000),
}


@dataclass(frozen=True)
class PageView:
    """The page's settings that a design file does not hold.

    Attributes
    ----------
    stage : str
        Name of the stage Optimize runs (a stage of the Design; the page adds a preset one).
    term_args : mapping
        The "<term> args" boxes, ``{term: {arg: value}}``: drafts kept also for terms of weight 0; a term of
        the stage carries its own arguments in the Design.
    """

    stage: str = "closure"
    term_args: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self):
        object.__setattr__(self, "term_args", freeze(dict(self.term_args)))


def stage_index(design: Design, name: str) -> int | None:
    """Index of the stage called ``name`` (an unnamed stage ``n`` is ``stage-<n + 1>``), or None."""
    for n, s in enumerate(design.stages):
        if (s.name or f"stage-{n + 1}") == name:
            return n
    return None


def _array(value, dtype=float) -> np.ndarray | None:
    if value is None:
        return None
    a = np.array(value, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Page:
    """The page's Design and view, with every value a control shows read from them (nothing stored twice).

    Parameters
    ----------
    design : Design
        In the page's normal form (:func:`page_design`).
    view : PageView
    """

    design: Design
    view: PageView = field(default_factory=PageView)

    # -- directrix -----------------------------------------------------------------------------------
    @cached_property
    def control_points(self) -> np.ndarray:
        """(K, 3) float array, read-only."""
        return _array(self.design.directrix.points)

    @property
    def K(self) -> int:
        return int(self.design.directrix.K)

    @property
    def M(self) -> int:
        return int(self.design.directrix.M)

    @property
    def closed(self) -> bool:
        return bool(self.design.directrix.closed)

    @property
    def name(self) -> str:
        return self.design.name

    def directrix(self) -> np.ndarray:
        """(M, 3) float array: spline samples of the control points."""
        return sampling_matrix(self.K, self.M, self.closed) @ self.control_points

    # -- generatrix ----------------------------------------------------------------------------------
    @property
    def kind(self) -> str:
        """``"line_network"`` (a graph generatrix), ``"cone_net"`` (a double cone-net) or ``"tube"``."""
        if self.design.generatrix.kind == "line_network":
            return "line_network"
        return "cone_net" if self.design.cone_net is not None else "tube"

    @property
    def network_preset(self) -> str | None:
        g = self.design.generatrix
        return (g.preset or None) if g.kind == "line_network" else None

    @cached_property
    def _network(self):
        from ctubes.design.build import network_generatrix

        P, E = network_generatrix(self.design)
        return _array(P), _array(E, np.int64)

    @property
    def edges(self) -> np.ndarray | None:
        """(E, 2) int array of a line-network generatrix (Fig. 20), None otherwise."""
        return self._network[1] if self.kind == "line_network" else None

    @property
    def profile_points(self) -> np.ndarray | None:
        """The profile's vertices when it is no regular polygon (points, a graph), None for a polygon."""
        g = self.design.generatrix
        if g.kind == "line_network":
            return self._network[0]
        return None if g.kind == "regular" else _array(g.points)

    @cached_property
    def cone_apices(self) -> np.ndarray | None:
        """(N, 4) homogeneous apices of a double cone-net (Appendix D), None otherwise."""
        if self.design.cone_net is None:
            return None
        from ctubes.variants.conenets import homogeneous_apices

        return homogeneous_apices(self.design.cone_net.apices)

    def cone_net_lengths(self) -> np.ndarray:
        """(N,) float array: the cone-net's signed lengths (their mean magnitude is :attr:`radius`)."""
        return np.asarray(self.design.cone_net.lengths, dtype=float)

    @property
    def N(self) -> int:
        g = self.design.generatrix
        if self.design.cone_net is not None:
            return len(self.design.cone_net.apices)
        if g.kind == "regular":
            return int(g.sides)
        return len(self.profile_points)

    @property
    def sides(self) -> int:
        """The regular polygon's (or the hollow-beam preset's) sides, else N."""
        g = self.design.generatrix
        return int(g.sides) if (g.kind == "regular" and self.design.cone_net is None) or self.network_preset \
            else self.N

    @property
    def sides_shown(self) -> int:
        return self.sides

    @property
    def radius(self) -> float:
        """The generatrix size the radius box shows: circumradius, the profile's mean radius or mean |length|."""
        g = self.design.generatrix
        if self.design.cone_net is not None:
            return float(np.abs(self.cone_net_lengths()).mean())
        if g.kind == "regular":
            return float(g.circumradius)
        return profile_radius(self.profile_points)

    @property
    def theta(self) -> float:
        """Rotation of the generatrix about the first edge, degrees."""
        return float(self.design.generatrix.theta)

    def profile(self) -> np.ndarray:
        """(N, 2) or (N, 3) float array: the generatrix profile."""
        from ctubes.design.build import profile

        return np.asarray(profile(self.design)[0], dtype=float)

    @property
    def closed_generatrix(self) -> bool:
        """Whether the strips close around (False for a line network: its strips are the graph's edges)."""
        g = self.design.generatrix
        if g.kind == "line_network":
            return False
        return bool(g.closed) and (g.kind != "regular" or g.sides >= 3)

    # -- construction --------------------------------------------------------------------------------
    @cached_property
    def apex(self) -> np.ndarray | None:
        """(M,) custom apex (``state["apex"]``), or None."""
        state = self.design.state or {}
        return _array(state.get("apex"))

    @property
    def apex_value(self) -> float:
        return float(self.design.tube.apex)

    @property
    def apex_mode(self) -> str:
        if self.apex is not None:
            return "custom"
        return "ones" if self.apex_value == 1.0 else "constant"

    def apex_values(self) -> np.ndarray:
        """(M,) float array for the current apex mode."""
        return np.asarray(self.apex) if self.apex is not None else np.full(self.M, self.apex_value)

    @cached_property
    def plane_normals(self) -> np.ndarray | None:
        """(M, 3) or (M, N, 3) custom plane normals (``state["plane_normals"]``), or None for bisectors."""
        state = self.design.state or {}
        return _array(state.get("plane_normals"))

    @property
    def normal_mode(self) -> str:
        return "bisector" if self.plane_normals is None else "custom"

    @property
    def symmetry(self) -> str:
        return "none" if self.design.symmetry is None else self.design.symmetry.kind

    @property
    def symmetry_order(self) -> int:
        s = self.design.symmetry
        return 3 if s is None else int(s.order)

    @property
    def symmetry_axis(self) -> tuple:
        return tuple(self.design.symmetry.axis) if self.design.symmetry else (0.0, 0.0, 1.0)

    @property
    def symmetry_center(self) -> tuple:
        return tuple(self.design.symmetry.center) if self.design.symmetry else (0.0, 0.0, 0.0)

    @property
    def mirror_normal(self) -> tuple:
        return tuple(self.design.symmetry.plane_normal) if self.design.symmetry else (1.0, 0.0, 0.0)

    def symmetry_args(self) -> dict:
        """Keyword arguments for :mod:`ctubes.explorer.symmetry` (kind, order, axis, center, plane_normal)."""
        return {"kind": self.symmetry, "order": self.symmetry_order, "axis": self.symmetry_axis,
                "center": self.symmetry_center, "plane_normal": self.mirror_normal}

    # -- optimize ------------------------------------------------------------------------------------
    @property
    def stage(self) -> str:
        return self.view.stage

    @property
    def stage_spec(self) -> StageSpec | None:
        """The Design's stage Optimize runs, or None when the Design lacks it."""
        n = stage_index(self.design, self.view.stage)
        return None if n is None else self.design.stages[n]

    @property
    def weights(self) -> dict:
        """``{term: weight}`` of the stage (every term of the page's list, 0 when the stage lacks it)."""
        from ctubes.explorer.stages import WEIGHT_TERMS

        spec = self.stage_spec
        own = {} if spec is None else spec.weights()
        return {**{t: 0.0 for t in WEIGHT_TERMS}, **own}

    @property
    def term_args(self) -> dict:
        """``{term: args}``: the boxes' drafts, then the stage terms' own arguments."""
        out = thaw(self.view.term_args)
        for t in () if self.stage_spec is None else self.stage_spec.terms:
            out[t.name] = {**out.get(t.name, {}), **thaw(t.args)}
        return out

    @property
    def max_iterations(self) -> int:
        spec = self.stage_spec
        return 200 if spec is None else int(spec.max_iterations)


def profile_radius(points) -> float:
    """Mean distance of a profile's vertices from its origin, in the profile plane (the first two coordinates)."""
    return float(np.linalg.norm(np.asarray(points, dtype=float)[:, :2], axis=1).mean())


def check_design(d: Design) -> None:
    """Raise :class:`InvalidInputError` naming the first value of the page's Design that is out of range."""
    p = Page(d)
    Q = p.control_points
    if Q is None or Q.ndim != 2 or Q.shape[1] != 3:
        raise InvalidInputError(f"control_points: expected shape (K, 3), received {None if Q is None else Q.shape}")
    if not np.isfinite(Q).all():
        raise InvalidInputError("control_points: expected finite coordinates, received NaN or inf")
    if len(Q) != p.K:
        raise InvalidInputError(f"K: expected {len(Q)} (the number of control points), received {p.K}")
    check_limit("K", p.K, 3 if p.closed else 2)
    check_limit("M", p.M)
    if p.kind == "tube" and d.generatrix.kind == "regular":
        check_limit("sides", p.sides)
    r = p.radius
    if not (math.isfinite(r) and LIMITS["radius"][0] <= r <= LIMITS["radius"][1]):
        raise InvalidInputError(f"radius: expected a number in [{LIMITS['radius'][0]:g}, {LIMITS['radius'][1]:g}], "
                                f"received {r!r}")
    if p.apex is not None and p.apex.shape != (p.M,):
        raise InvalidInputError(f"apex: custom apex mode needs an array of shape ({p.M},), received {p.apex.shape}")
    P = p.plane_normals
    if P is not None and P.shape not in {(p.M, 3), (p.M, p.N, 3)}:
        raise InvalidInputError(f"plane_normals: custom normal mode needs shape ({p.M}, 3) or ({p.M}, {p.N}, 3), "
                                f"received {P.shape}")
    if P is not None and p.kind == "cone_net":
        raise InvalidInputError("normal_mode: a double cone-net takes its planes from the apices (expected "
                                "'bisector'), received 'custom'")


def check_limit(name: str, value, lo: int | None = None) -> int:
    """``value`` as an integer within ``LIMITS[name]`` (``lo`` overrides the lower end), checked before anything
    of that size is allocated: a typed 1000000000 must be refused, not resampled (issue 13 bug A).

    >>> check_limit("K", 12.0)
    12
    >>> check_limit("K", 1e9)
    Traceback (most recent call last):
    ...
    ctubes.errors.InvalidInputError: K: expected an integer in [3, 200], received 1000000000.0
    """
    lo_default, hi = LIMITS[name]
    lo = lo_default if lo is None else lo
    ok = not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating) and \
        math.isfinite(value) and int(value) == value and lo <= value <= hi
    if not ok:
        raise InvalidInputError(f"{name}: expected an integer in [{lo}, {hi}], received {value!r}")
    return int(value)


def number_value(value, name: str = "") -> float:
    """A number box's value as a float (a non-numeric value is refused like an out-of-range one)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InvalidInputError(f"{name + ': ' if name else ''}expected a number, received {value!r}")
    return float(value)


def resample_control_points(control_points, closed: bool, K: int) -> np.ndarray:
    """The ``(K, 3)`` samples of the spline through ``control_points (K0, 3)`` at ``K`` new control-point parameters
    (periodic when ``closed``): the page's K slider keeps the curve while changing its control points.

    >>> Q = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    >>> resample_control_points(Q, False, 5)[:, 0].round(6).tolist()
    [0.0, 0.5, 1.0, 1.5, 2.0]
    """
    Q = np.asarray(control_points, dtype=float)
    K0 = Q.shape[0]
    if closed:
        # Periodic samples at t = k / K: sample densely on a grid that contains them.
        return (sampling_matrix(K0, K + 1, True) @ Q)[:K]
    return sampling_matrix(K0, K, False) @ Q


def resample_along(values, M: int) -> np.ndarray | None:
    """Linear resampling of per-sample arrays ``(M0, ...)`` to ``M`` samples, by parameter t in [0, 1]."""
    if values is None:
        return None
    v = np.asarray(values, dtype=float)
    t0 = np.linspace(0.0, 1.0, v.shape[0])
    t = np.linspace(0.0, 1.0, M)
    flat = v.reshape(v.shape[0], -1)
    out = np.stack([np.interp(t, t0, flat[:, c]) for c in range(flat.shape[1])], axis=1)
    return out.reshape((M,) + v.shape[1:])


def page_design(design: Design, params=None) -> Design:
    """``design`` in the page's normal form (see the module): the same tube, every control in one place.

    Parameters
    ----------
    design : Design
        A loaded design (a lock file's ``[state]`` is folded into its sections).
    params : ctubes.optimize.TubeParams, optional
        Its variables, when already known (default: :func:`ctubes.design.build.tube_params`).
    """
    from ctubes.design.build import tube_params

    params = tube_params(design) if params is None else params
    state = dict(design.state or {})
    Q = np.asarray(params.control_points, dtype=float)
    directrix = Directrix(points=freeze(Q), closed=bool(params.closed), K=len(Q), M=int(params.M))
    g = design.generatrix
    theta = float(np.degrees(state["theta"])) if "theta" in state else float(g.theta)
    k = float(params.scale)
    if design.cone_net is not None:
        generatrix = g
    elif g.kind == "regular":
        generatrix = dataclasses.replace(g, circumradius=float(g.circumradius) * k, theta=theta, scale=1.0)
    elif g.kind == "line_network" and g.preset:
        generatrix = dataclasses.replace(g, outer=float(g.outer) * k, inner=float(g.inner) * k, theta=theta,
                                         scale=1.0)
    else:
        generatrix = dataclasses.replace(g, points=freeze(np.asarray(g.points, dtype=float) * k), theta=theta,
                                         scale=1.0)
    apex, tube_apex = params.apex, float(design.tube.apex)
    if apex is not None and np.all(np.asarray(apex) == apex[0]):
        apex, tube_apex = None, float(apex[0])
    new_state = {k_: freeze(v) for k_, v in (("plane_normals", params.plane_normals), ("apex", apex))
                 if v is not None}
    return dataclasses.replace(design, directrix=directrix, generatrix=generatrix,
                               tube=TubeInit(plane_normals="bisector", apex=tube_apex),
                               state=MappingProxyType(new_state) if new_state else None)


def example_design(name: str = "trefoil", K: int = 12, M: int = 200, sides: int = 3, radius: float | None = None,
                   **curve_params) -> Design:
    """The page's Design of one of :data:`ctubes.core.curves.CURVES` (a regular-polygon generatrix, no stages).

    Examples
    --------
    >>> d = example_design("trefoil", K=12, M=100)
    >>> d.directrix.K, d.directrix.closed, d.generatrix.sides
    (12, True, 3)
    """
    from ctubes.core.curves import sample_curve
    from ctubes.design.load import design_from_dict

    if name not in CURVES:
        raise InvalidInputError(f"example: expected one of {sorted(CURVES)}, received {name!r}")
    if radius is None:
        Q = np.asarray(sample_curve(name, K, **curve_params), dtype=float)
        radius = 0.04 * float(np.linalg.norm(np.ptp(Q, axis=0)))
    sides = check_limit("sides", sides)
    # sides = 2 is an open generatrix, one strip: a segment, not a polygon
    generatrix = {"kind": "polygon", "points": [[radius, 0.0], [-radius, 0.0]], "closed": False} if sides == 2 else \
        {"kind": "regular", "sides": sides, "circumradius": float(radius)}
    directrix = {"curve": name, "K": int(K), "M": int(M), **({"params": curve_params} if curve_params else {})}
    doc = {"design": {"name": name}, "directrix": directrix, "generatrix": generatrix}
    return page_design(design_from_dict(doc, "example", Path("."), name))
