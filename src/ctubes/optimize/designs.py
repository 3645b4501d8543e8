"""Problem builders for the designs of Table 1 that need no outside data.

Each builder returns :class:`Design` objects: initial :class:`TubeParams`, the
stages to run, and what the benchmark should measure. Weights are ours (the
paper does not list them); discretizations are Table 1's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ctubes.core.generatrix import regular_polygon
from ctubes.core.metrics import closure_error as _closure_error
from ctubes.core.metrics import closure_report, signed_gluing_edge_lengths
from ctubes.core.mtube import bisector_normals, defect_angle
from ctubes.optimize.params import TubeParams
from ctubes.optimize.stage import Stage
from ctubes.optimize.symmetry import Symmetry
from ctubes.optimize.terms import Term, cross_section_diameters

TREFOIL_K, TREFOIL_M = 18, 199  # 3 x 6 control points, 3 x 66 edges


@dataclass
class Design:
    """One row of Table 1.

    Attributes
    ----------
    name : str
        Starts with the figure, e.g. ``fig9-1``.
    params : TubeParams
        Initial parameters (ignored when ``start_from`` is set).
    stages : list of Stage
    start_from : str or None
        Name of a design whose final parameters start this one (Fig. 9 (4) starts from (3)).
    shift : int or None
        Prescribed cyclic pairing for the closure error; None uses the best shift.
    notes : dict
        Extra facts for the report (e.g. the naive scaling's non-planarity of Fig. 11).
    """

    name: str
    params: TubeParams
    stages: list
    start_from: str | None = None
    shift: int | None = None
    notes: dict = field(default_factory=dict)


def _cap(max_iterations):
    def it(n: int) -> int:
        return n if max_iterations is None else min(n, max_iterations)

    return it


def trefoil_params() -> TubeParams:
    """Fig. 9's initial M-tube: trefoil spline (K = 18), M = 199, triangle of circumradius 0.3."""
    return TubeParams.from_curve("trefoil", TREFOIL_K, TREFOIL_M, regular_polygon(3, 0.3))


def fig9_designs(max_iterations: int | None = None) -> list[Design]:
    """Fig. 9 (1)-(4): closure of the trefoil by the directrix (C, C~), by the plane normals, then with apex values.

    Examples
    --------
    >>> [d.name for d in fig9_designs()]
    ['fig9-1', 'fig9-2', 'fig9-3', 'fig9-4']
    """
    p = trefoil_params()
    sym = Symmetry("rotation", order=3, axis=(0.0, 0.0, 1.0))
    it = _cap(max_iterations)
    regular_p = [Term("normal_smoothness", 0.1), Term("unit_normals", 1.0)]
    d1 = Design("fig9-1", p, [Stage("fig9-1", ["control_points"], terms=[
        Term("target_fit", 1.0), Term("closure", 100.0)], symmetry=sym, max_iterations=it(1000))])
    d2 = Design("fig9-2", p, [Stage("fig9-2", ["control_points"], terms=[
        Term("target_fit", 1.0), Term("closure_exact", 1000.0, {"shift": 0})], symmetry=sym,
        max_iterations=it(1000))], shift=0)
    d3 = Design("fig9-3", p, [Stage("fig9-3", ["plane_normals"], terms=[
        Term("closure_exact", 1000.0, {"shift": 0}), *regular_p], symmetry=sym, max_iterations=it(1000))], shift=0)
    d4 = Design("fig9-4", p, [Stage("fig9-4", ["plane_normals", "apex"], terms=[
        Term("diameter", 100.0), Term("closure_exact", 1000.0, {"shift": 0}), *regular_p,
        Term("apex_smoothness", 0.1)], symmetry=sym, max_iterations=it(1000))], start_from="fig9-3", shift=0)
    return [d1, d2, d3, d4]


def fig10_directrix_points(count: int = 100, amplitude: float = 0.5, lobes: int = 5, height: float = 0.25):
    """A closed five-lobed curve curved tightly enough that the M-tube of a 0.25 triangle folds over (Fig. 10)."""
    s = 2 * np.pi * np.arange(count) / count
    r = 1 + amplitude * np.cos(lobes * s)
    return np.c_[r * np.cos(s), r * np.sin(s), height * np.sin(lobes * s)]


def fig10_designs(max_iterations: int | None = None) -> list[Design]:
    """Fig. 10: plane normals recover a fold-free tube, planar then non-planar cross-sections (K = M = 100)."""
    it = _cap(max_iterations)
    base = TubeParams(fig10_directrix_points(), True, 100, regular_polygon(3, 0.25))
    P = bisector_normals(base.directrix())
    mtube = base.tube()
    shift = closure_report(mtube.vertices)["best_shift"]
    out = []
    for name, normals in (("fig10-planar", P), ("fig10-nonplanar", np.repeat(P[:, None], 3, axis=1))):
        terms = [Term("closure_exact", 100.0, {"shift": shift}), Term("gluing_edges", 1e4, {"l_min": 0.1}),
                 Term("normal_smoothness", 0.1), Term("unit_normals", 1.0)]
        out.append(Design(name, base.replace(plane_normals=normals),
                          [Stage(name, ["plane_normals"], terms=terms, max_iterations=it(3000))], shift=shift,
                          notes={"mtube_negative_gluing_edges": int((gluing_ratio(mtube) < 0).sum())}))
    return out


def gluing_ratio(tube) -> np.ndarray:
    """Signed gluing-edge lengths of eq. (8) over the directrix edge lengths, ``(M - 1, N)``."""
    lengths = np.asarray(signed_gluing_edge_lengths(tube.vertices, tube.directrix))
    edges = np.linalg.norm(np.diff(tube.directrix, axis=0), axis=1)
    return lengths / edges[:, None]


def fig11_scaling(M: int) -> np.ndarray:
    """Fig. 11's cross-section scale along the tube: 1 at the ends, 1.6 in the middle."""
    t = np.linspace(0.0, 1.0, M)
    return 1.0 + 0.6 * np.sin(np.pi * t) ** 2


def fig11_designs(max_iterations: int | None = None) -> list[Design]:
    """Fig. 11: an open M-tube (K = 11, M = 22, pentagon) scaled along the directrix by P and a."""
    it = _cap(max_iterations)
    p = TubeParams.from_curve("helix", 11, 22, regular_polygon(5, 0.25), radius=1.0, pitch=1.2, turns=0.6)
    mtube = p.tube()
    s = fig11_scaling(p.M)
    X = mtube.directrix
    naive = X[:, None, :] + s[:, None, None] * (mtube.vertices - X[:, None, :])
    from ctubes.core.metrics import max_quad_nonplanarity

    d0 = cross_section_diameters(mtube.vertices, X, False)
    terms = [Term("diameter", 100.0, {"target": (s * d0).tolist()}),
             Term("end_match", 100.0, {"index": -1, "target": naive[-1].tolist()}),
             Term("normal_smoothness", 0.1), Term("apex_smoothness", 0.1), Term("unit_normals", 1.0)]
    P = bisector_normals(X)
    stage = Stage("fig11", ["plane_normals", "apex"], terms=terms, freeze={"plane_normals": [0]},
                  max_iterations=it(2000))
    notes = {"naive_max_quad_nonplanarity": max_quad_nonplanarity(naive, True), "scale": s.tolist()}
    return [Design("fig11", p.replace(plane_normals=P, apex=np.ones(p.M)), [stage], notes=notes)]


def torus_knot_params(minor_radius: float, K: int = 84, M: int = 470, circumradius: float = 0.06) -> TubeParams:
    """Fig. 12's (1, 7) torus knot on a torus of major radius 1, square generatrix."""
    return TubeParams.from_curve("torus_knot", K, M, regular_polygon(4, circumradius), p=1, q=7, major_radius=1.0,
                                 minor_radius=float(minor_radius))


def closing_minor_radius(lo: float = 0.2, hi: float = 0.21, tol: float = 1e-7) -> tuple[float, int]:
    """Bisection (as Maekawa and Scholz do) for the minor radius whose rotation-minimizing M-tube closes.

    The defect angle, wrapped to ``(-pi, pi]``, changes sign once in ``[lo, hi]``.

    Returns
    -------
    (minor_radius, bisection steps)
    """
    def f(r):
        phi = defect_angle(torus_knot_params(r).directrix())
        return (phi + np.pi) % (2 * np.pi) - np.pi

    flo, fhi = f(lo), f(hi)
    if np.sign(flo) == np.sign(fhi):
        raise ValueError(f"closing_minor_radius: the defect angle does not change sign on [{lo}, {hi}]")
    steps = 0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if np.sign(fm) == np.sign(flo):
            lo, flo = mid, fm
        else:
            hi = mid
        steps += 1
    return 0.5 * (lo + hi), steps


def lobe_shift(params: TubeParams, sym: Symmetry) -> int:
    """Cyclic shift with which the M-tube's cross-section ending the first lobe best matches the rotated first."""
    tube = params.tube()
    Mp = (params.M - 1) // sym.order
    image = sym.transform_points(tube.vertices[0])
    errors = [np.linalg.norm(np.roll(image, -k, axis=0) - tube.vertices[Mp], axis=1).max() for k in range(params.N)]
    return int(np.argmin(errors))


def fig12_designs(minor_radii=(0.2, 0.205, 0.25), max_iterations: int | None = None) -> list[Design]:
    """Fig. 12: the C-tube closes for any minor radius, with strips exactly 7-fold symmetric."""
    it = _cap(max_iterations)
    sym = Symmetry("rotation", order=7, axis=(0.0, 0.0, 1.0))
    out = []
    for r in minor_radii:
        p = torus_knot_params(r)
        Mp = (p.M - 1) // 7
        k = lobe_shift(p, sym)
        terms = [Term("end_match", 1e4, {"index": Mp, "shift": k}), Term("normal_smoothness", 0.1),
                 Term("unit_normals", 1.0)]
        name = f"fig12-r{r:g}"
        stage = Stage(name, ["plane_normals"], terms=terms, symmetry=sym, max_iterations=it(2000))
        mt = closure_report(p.tube().vertices)
        out.append(Design(name, p.replace(plane_normals=bisector_normals(p.directrix())), [stage],
                          shift=(7 * k) % p.N, notes={"lobe_shift": k, "mtube_closure_error": mt["closure_error"]}))
    return out


def all_designs(max_iterations: int | None = None) -> list[Design]:
    """Every design of the benchmark, in the order of Table 1."""
    return (fig9_designs(max_iterations) + fig10_designs(max_iterations) + fig11_designs(max_iterations)
            + fig12_designs(max_iterations=max_iterations))


def closure_error(tube, shift: int | None) -> float:
    """Largest end-to-start vertex distance over the generatrix diagonal, prescribed or best shift."""
    if shift is None:
        return closure_report(tube.vertices)["closure_error"]
    return _closure_error(tube.vertices, shift)
