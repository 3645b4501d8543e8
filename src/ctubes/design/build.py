"""From a validated design to the objects the library works with.

``tube_params`` gives :class:`ctubes.optimize.TubeParams`, ``stages`` the
:class:`ctubes.optimize.Stage` list, ``fabrication_options`` the
:class:`ctubes.fabrication.FabricationOptions`.

>>> from ctubes.design import load_design
>>> p = tube_params(load_design("trefoil-lamp"))
>>> p.control_points.shape, p.M, p.N, p.closed
((18, 3), 199, 3, True)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ctubes.core import gallery_curves
from ctubes.core.curves import CURVES, sample_curve
from ctubes.core.generatrix import regular_polygon
from ctubes.core.mtube import bisector_normals
from ctubes.design.model import Design, thaw
from ctubes.design.schema import UNIT_FIELDS
from ctubes.errors import InvalidInputError
from ctubes.fabrication.options import MM_PER_UNIT

__all__ = [
    "DEFAULT_SIZE_MM", "fabrication_options_for",
    "BUILTIN_SURFACES", "control_points", "fabrication_options", "network_generatrix", "profile", "resample_polyline",
    "stages", "symmetry", "target_directrix", "term_args", "tube_params",
]


def resample_polyline(points, count: int, closed: bool) -> np.ndarray:
    """``count`` points equispaced by arc length along a polyline.

    A closed polyline's samples exclude the end point (periodic control points); a
    repeated last point in ``points`` is ignored.

    Parameters
    ----------
    points : (P, 3) float array
    count : int
    closed : bool

    Returns
    -------
    (count, 3) float array

    Examples
    --------
    >>> sq = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    >>> resample_polyline(sq, 8, closed=True)[:3].tolist()
    [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]]
    """
    P = np.asarray(points, dtype=float)
    if closed:
        if np.allclose(P[0], P[-1]):
            P = P[:-1]
        P = np.vstack([P, P[:1]])
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if (seg <= 0).any():
        k = int(np.flatnonzero(seg <= 0)[0])
        raise InvalidInputError(f"directrix: consecutive points {k} and {k + 1} coincide")
    s = np.r_[0.0, np.cumsum(seg)]
    targets = (np.arange(count) / count if closed else np.linspace(0.0, 1.0, count)) * s[-1]
    return np.stack([np.interp(targets, s, P[:, c]) for c in range(3)], -1)


def control_points(design) -> tuple[np.ndarray, bool]:
    """Spline control points ``Q`` of the initial directrix and whether it is closed.

    Returns
    -------
    Q : (K, 3) float array
    closed : bool
    """
    d = design.directrix
    K = d.K
    if d.curve:
        Q = sample_curve(d.curve, K, **d.params)
        closed = CURVES[d.curve].closed
    else:
        if d.points is not None:
            pts = np.asarray(d.points, dtype=float)
        else:
            from ctubes.core.curves import load_polyline
            pts = load_polyline(d.file)
        closed = bool(d.closed)
        Q = pts if (len(pts) == K and not (closed and np.allclose(pts[0], pts[-1]))) else \
            resample_polyline(pts, K, closed)
    Q = Q * d.scale + np.asarray(d.offset, dtype=float)
    return Q, closed


def profile(design) -> tuple[np.ndarray, bool]:
    """The generatrix profile ``(N, 2)`` or ``(N, 3)`` and whether it is closed."""
    g = design.generatrix
    if g.kind == "regular":
        return regular_polygon(g.sides, g.circumradius, np.radians(g.phase)), g.closed
    if g.kind == "line_network":
        # optimization sees the graph's vertices as an open polyline: per-vertex terms are unaffected
        return network_generatrix(design)[0], False
    return np.asarray(g.points, dtype=float), g.closed


def network_generatrix(design) -> tuple[np.ndarray, np.ndarray]:
    """Graph vertices ``(N, 2)`` and edges ``(E, 2)`` of a ``kind = "line_network"`` generatrix."""
    from ctubes.variants.line_network import hollow_beam_profile

    g = design.generatrix
    if g.preset == "hollow_beam":
        phase = None if g.phase == 0.0 else float(np.radians(g.phase))
        return hollow_beam_profile(g.sides, g.outer, g.inner, g.supports, phase)
    return np.asarray(g.points, dtype=float), np.asarray(g.edges, dtype=int)


def target_directrix(design, *, distinct: bool = False) -> np.ndarray:
    """The directrix of the design's initial control points, the fitting target ``X_target`` of eq. (5).

    Parameters
    ----------
    distinct : bool
        Drop a closed directrix's last vertex, which repeats the first: the point set the chamfer
        distance of ``target_fit`` (eq. (5)) compares, each vertex once, as the optimizer's own default
        target does. ``pointwise_fit`` needs all M vertices (one per directrix vertex).

    Returns
    -------
    (M, 3) float array, or (M - 1, 3) when ``distinct`` and the directrix is closed
    """
    from ctubes.core.spline import sampling_matrix
    Q, closed = control_points(design)
    X = sampling_matrix(len(Q), design.directrix.M, closed) @ Q
    return np.asarray(X[:-1] if distinct and closed else X)


def tube_params(design, initial: bool = False):
    """The design's :class:`ctubes.optimize.TubeParams` (the solver's variables): from ``[state]`` if present.

    This is the one conversion from a :class:`ctubes.design.model.Design` to the optimizer's state; the CLI,
    the explorer and the benchmarks all use it.

    Parameters
    ----------
    design : ctubes.design.model.Design
    initial : bool
        Ignore ``[state]``: the tube the design file describes before any run.
    """
    from ctubes.optimize.params import TubeParams

    Q, closed = control_points(design)
    prof, closed_g = profile(design)
    g, t = design.generatrix, design.tube
    M = design.directrix.M
    normals = None
    if t.plane_normals == "bisector_per_vertex":
        X = TubeParams(control_points=Q, closed=closed, M=M, profile=prof).directrix()
        normals = np.repeat(bisector_normals(X)[:, None, :], len(prof), axis=1)
    apex = None if t.apex == 1.0 else np.full(M, float(t.apex))
    params = TubeParams(control_points=Q, closed=closed, M=M, profile=prof, closed_generatrix=closed_g,
                        plane_normals=normals, apex=apex, theta=float(np.radians(g.theta)),
                        scale=float(g.scale))
    state = design.state
    if state and not initial:
        changes = {k: (np.asarray(v, dtype=float) if isinstance(v, tuple | list) else float(v))
                   for k, v in state.items()}
        params = params.replace(**changes)
        params.__post_init__()  # re-validate the shapes of the restored arrays
    return params


def symmetry(design):
    """The design's :class:`ctubes.optimize.Symmetry`, or None."""
    s = design.symmetry
    if s is None:
        return None
    from ctubes.optimize.symmetry import Symmetry
    order = s.order if s.kind == "rotation" else 2
    step = (s.step or None) if s.kind == "rotation" else None
    return Symmetry(s.kind, order=order, axis=tuple(s.axis), center=tuple(s.center), plane_normal=tuple(s.plane_normal),
                    step=step)


def _resample_values(values, M: int, closed: bool) -> list[float]:
    """Per-vertex values from a list of any length, linearly interpolated in ``t`` (periodic when closed)."""
    v = np.asarray(values, dtype=float)
    if len(v) == M:
        return v.tolist()
    if len(v) == 1:
        return np.full(M, v[0]).tolist()
    t = np.linspace(0.0, 1.0, M)
    if closed:
        knots = np.arange(len(v) + 1) / len(v)
        return np.interp(t, knots, np.r_[v, v[:1]]).tolist()
    return np.interp(t, np.linspace(0.0, 1.0, len(v)), v).tolist()


BUILTIN_SURFACES = {"enneper": "enneper_surface"}
#: ``[fabrication]`` keys of the design file that are not ``FabricationOptions`` fields.
DESIGN_ONLY_FABRICATION = ("enabled", "min_strip_width")


def term_args(design, term: dict) -> dict:
    """A term's arguments as the optimizer takes them.

    - ``target_fit`` and ``pointwise_fit`` without a ``target`` fit the design's initial
      directrix (so a later stage or a restart from ``[state]`` keeps the original target);
    - ``diameter.target`` lists of any length are resampled to M values;
    - ``surface.mesh`` may name a generated surface (``"enneper"`` or ``"enneper:1.2"``, the
      disc radius) instead of a file; a file path is relative to the design file.
    """
    args = thaw(term["args"])
    _, closed = control_points(design)
    if term["name"] in ("target_fit", "pointwise_fit") and "target" not in args:
        # target_fit's chamfer mean counts a closed curve's seam vertex once, pointwise_fit needs all M
        args["target"] = target_directrix(design, distinct=term["name"] == "target_fit").tolist()
    if term["name"] == "diameter" and isinstance(args.get("target"), list):
        args["target"] = _resample_values(args["target"], design.directrix.M, closed)
    if term["name"] == "surface" and isinstance(args.get("mesh"), str):
        name, _, param = args["mesh"].partition(":")
        if name in BUILTIN_SURFACES:
            V, F = getattr(gallery_curves, BUILTIN_SURFACES[name])(*( [float(param)] if param else []))
            del args["mesh"]
            args["vertices"], args["faces"] = V.tolist(), F.tolist()
        else:
            args["mesh"] = str((design.base_dir / args["mesh"]).expanduser())
    return args


def stages(design) -> list:
    """The design's stages as :class:`ctubes.optimize.Stage` objects."""
    from ctubes.optimize import Stage, Term

    sym = symmetry(design)
    out = []
    for n, s in enumerate(design.stages):
        terms = [Term(t.name, float(t.weight), term_args(design, t)) for t in s.terms]
        out.append(Stage(name=s.name or f"stage-{n + 1}", variables=list(s.variables),
                         freeze={k: list(v) for k, v in s.freeze.items()}, terms=terms,
                         symmetry=sym if s.symmetry else None, max_iterations=int(s.max_iterations),
                         gtol=float(s.gtol), ftol=float(s.ftol)))
    return out


def fabrication_options(doc, **changes):
    """The :class:`ctubes.fabrication.FabricationOptions` of a Design (or of its validated document).

    ``changes`` override single fields (e.g. ``max_segment_length``).
    """
    from ctubes.fabrication.options import FabricationOptions

    if isinstance(doc, Design):
        doc = {"fabrication": doc.fabrication.to_table(), "units": doc.units.to_table()}
    fab = {k: v for k, v in doc["fabrication"].items() if k not in DESIGN_ONLY_FABRICATION}
    for key, field in UNIT_FIELDS.items():
        fab[field] = doc["units"][key]
    fab.update(changes)
    return FabricationOptions.from_dict(fab)


#: Largest extent (mm) of a design that gives no physical size (`[units]` scale, target_length, tube_radius all 0).
DEFAULT_SIZE_MM = 100.0


def fabrication_options_for(design, tube):
    """The design's fabrication options, sized: a design without a size is ``DEFAULT_SIZE_MM`` across.

    "Across" is the largest side of the tube's bounding box.
    """

    options = fabrication_options(design.doc)
    if options.scale == 0 and options.target_length == 0 and options.tube_radius == 0:
        extent = float(np.max(np.ptp(np.asarray(tube.vertices).reshape(-1, 3), axis=0)))
        if extent > 0:
            options = dataclasses.replace(options, scale=DEFAULT_SIZE_MM / MM_PER_UNIT[options.units] / extent)
    return options
