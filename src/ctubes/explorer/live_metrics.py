"""The metrics shown beside the view, each with the bound that turns it red."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ctubes.core.metrics import (
    closure_error,
    closure_report,
    max_quad_nonplanarity,
    quad_nonplanarity,
    signed_gluing_edge_lengths,
)
from ctubes.core.mtube import defect_angle
from ctubes.core.tube import Tube

__all__ = [
    "CLOSURE_MAX", "CONE_RULINGS_MAX", "DEFECT_TOLERANCE_DEG", "EXACT_INTERSECTION_QUADS", "intersection_count",
    "live_metrics", "Metric", "metrics_markdown", "PLANARITY_MAX", "self_intersections",
]

#: Bounds: planarity as the package guarantees, closure as a fabrication tolerance (relative to
#: the cross-section size), defect angle within one degree of an angle that closes a regular n-gon.
PLANARITY_MAX = 1e-10
CLOSURE_MAX = 1e-3
DEFECT_TOLERANCE_DEG = 1.0


@dataclass(frozen=True)
class Metric:
    """One displayed value.

    Attributes
    ----------
    name, label : str
    value : float
    ok : bool
        False turns it red.
    text : str
        Formatted value.
    bound : str
        Human-readable bound.
    """

    name: str
    label: str
    value: float
    ok: bool
    text: str
    bound: str


def self_intersections(tube: Tube, max_sections: int = 400) -> int:
    """Pairs of directrix samples closer than the sum of their cross-section radii, not neighbours on the tube.

    A cheap proxy for the tube passing through itself: two cross-sections overlap when
    their centres are closer than their radii allow and they are farther apart along the
    directrix than the overlap distance itself (so consecutive sections don't count).

    Parameters
    ----------
    tube : ctubes.Tube
    max_sections : int
        Cross-sections examined (every ``ceil(M / max_sections)``-th one).

    Returns
    -------
    int
        Overlapping pairs among the examined sections.

    Examples
    --------
    >>> from ctubes.explorer.design import example_design
    >>> from ctubes.explorer.pipeline import build
    >>> self_intersections(build(example_design("trefoil", M=150)).tube)
    0
    """
    X, V = tube.directrix, tube.vertices
    if tube.closed_directrix:
        X, V = X[:-1], V[:-1]
    # A few hundred sections suffice to see an overlap and keep this off the drag path's budget.
    stride = max(1, -(-len(X) // max_sections))
    X, V = X[::stride], V[::stride]
    r = np.linalg.norm(V - X[:, None], axis=-1).max(axis=1)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))]
    total = arc[-1] + (np.linalg.norm(X[-1] - X[0]) if tube.closed_directrix else 0.0)
    pairs = cKDTree(X).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if pairs.size == 0:
        return 0
    a, b = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(X[a] - X[b], axis=1)
    along = np.abs(arc[a] - arc[b])
    if tube.closed_directrix:
        along = np.minimum(along, total - along)
    reach = r[a] + r[b]
    # Along-curve separation beyond pi/2 times the reach: a bend that tight is a real overlap.
    return int(np.count_nonzero((dist < reach) & (along > 0.5 * np.pi * reach)))


def _nearest_closing_angle(phi_deg: float, n: int) -> float:
    step = 360.0 / n
    return abs((phi_deg + 0.5 * step) % step - 0.5 * step)


#: Quads up to which the exact self-intersection test (:mod:`ctubes.core.intersections`) runs on committed changes.
EXACT_INTERSECTION_QUADS = 2400


def intersection_count(tube: Tube, exact: bool) -> tuple[int, str]:
    """Self-intersections and how they were counted (``"exact"`` quad pairs or ``"approx."`` section pairs)."""
    if exact and (tube.M - 1) * tube.num_strips <= EXACT_INTERSECTION_QUADS:
        try:
            from ctubes.core.intersections import self_intersections as exact_self_intersections
        except ImportError:
            pass
        else:
            return len(exact_self_intersections(tube)), "exact"
    return self_intersections(tube), "approx."


def live_metrics(tube: Tube, exact: bool = False) -> list[Metric]:
    """The page's metrics for ``tube``.

    Parameters
    ----------
    tube : ctubes.Tube
    exact : bool
        Use the exact quad-pair intersection test when the tube is small enough
        (:data:`EXACT_INTERSECTION_QUADS`); the cheap section-pair proxy otherwise.

    Returns
    -------
    list of Metric
        closure error and defect angle (closed directrix only), minimal gluing-edge length,
        planarity, self-intersections. A line network (a tube with ``edges``) has no cyclic order of
        its gluing curves: its closure error takes no shift, its defect angle reads "n/a", and the
        largest number of strips per gluing curve is added. A double cone-net (``tube.meta["cone_apices"]``)
        adds how far each strip is from a cone (:func:`ctubes.variants.conenets.ruling_concurrency`).
    """
    if hasattr(tube, "edges"):
        return _network_metrics(tube, exact)
    out = []
    if tube.closed_directrix:
        rep = closure_report(tube.vertices)
        err = rep["closure_error"]
        text = f"{err:.2e} (shift {rep['best_shift']})"
        out.append(Metric("closure_error", "closure error", err, err <= CLOSURE_MAX, text, f"<= {CLOSURE_MAX:g}"))
        phi = float(np.degrees(defect_angle(tube.directrix)))
        if tube.closed_generatrix:
            off = _nearest_closing_angle(phi, tube.N)
            out.append(Metric("defect_angle", "defect angle", phi, off <= DEFECT_TOLERANCE_DEG,
                              f"{phi:.2f}° ({off:.2f}° from k·{360 / tube.N:.4g}°)",
                              f"within {DEFECT_TOLERANCE_DEG:g}° of k·360°/N"))
        else:
            out.append(Metric("defect_angle", "defect angle", phi, True, f"{phi:.2f}°", "-"))
    out.append(_gluing_edges(tube.vertices, tube.directrix))
    planar = max_quad_nonplanarity(tube.vertices, tube.closed_generatrix)
    out.append(Metric("planarity", "max non-planarity", planar, planar <= PLANARITY_MAX, f"{planar:.1e}",
                      f"<= {PLANARITY_MAX:g}"))
    out.append(_intersections(tube, exact))
    if tube.meta.get("cone_apices") is not None and tube.M >= 3:
        from ctubes.variants.conenets import ruling_concurrency

        worst = float(ruling_concurrency(tube.vertices, tube.closed_generatrix).max())
        out.append(Metric("cone_rulings", "strip rulings off one point", worst, worst <= CONE_RULINGS_MAX,
                          f"{worst:.1e}", f"<= {CONE_RULINGS_MAX:g} (cones)"))
    return out


#: Largest :func:`ctubes.variants.conenets.ruling_concurrency` of a double cone-net's strips (rounding only).
CONE_RULINGS_MAX = 1e-8


def _gluing_edges(V, X) -> Metric:
    """The shortest signed gluing edge (eq. (8)), shown relative to the mean directrix edge.

    An absolute length reads -1e+06 on a tube much wider than its directrix; relative to the directrix step it
    reads as what eq. (8) compares with l_min, and anything beyond a thousand steps is shown as such.
    """
    lengths = np.asarray(signed_gluing_edge_lengths(V, X))
    lmin = float(lengths.min())
    step = float(np.linalg.norm(np.diff(np.asarray(X), axis=0), axis=1).mean()) or 1.0
    rel = lmin / step
    text = f"{rel:.3f} × directrix edge" if abs(rel) < 1000 else ("< -1000 ×" if rel < 0 else "> 1000 ×")
    return Metric("min_gluing_edge_length", "min gluing edge", lmin, lmin > 0, text, "> 0")


def _intersections(tube, exact: bool) -> Metric:
    count, how = intersection_count(tube, exact)
    return Metric("self_intersections", "self-intersections", float(count), count == 0, f"{count} ({how})", "0")


def _network_metrics(tube, exact: bool) -> list[Metric]:
    """:func:`live_metrics` of a line-network tube, on its graph's strips."""
    out = []
    V = tube.vertices
    if tube.closed_directrix:
        # The graph's vertices have no cyclic order, so the ends must meet vertex by vertex (no shift).
        err = closure_error(V, 0)
        out.append(Metric("closure_error", "closure error", err, err <= CLOSURE_MAX, f"{err:.2e} (no shift)",
                          f"<= {CLOSURE_MAX:g}"))
    out.append(Metric("defect_angle", "defect angle", float("nan"), True, "n/a", "a graph has no holonomy angle"))
    out.append(_gluing_edges(V, tube.directrix))
    faces, _ = tube.faces()
    planar = float(quad_nonplanarity(V.reshape(-1, 3)[faces]).max())
    out.append(Metric("planarity", "max non-planarity", planar, planar <= PLANARITY_MAX, f"{planar:.1e}",
                      f"<= {PLANARITY_MAX:g}"))
    out.append(_intersections(tube, exact))
    degree = int(tube.degrees().max())
    out.append(Metric("max_strips_per_gluing_curve", "max strips per gluing curve", float(degree), True,
                      f"{degree} ({tube.num_strips} strips)", "-"))
    return out


def metrics_markdown(metrics: list[Metric], revision: int | None = None) -> str:
    """An HTML table of ``metrics``, values out of bounds in red (viser renders it in the side panel)."""
    rows = []
    for m in metrics:
        color = "#1a7f37" if m.ok else "#d1242f"
        rows.append(f'<tr data-metric="{m.name}" data-ok="{str(m.ok).lower()}"><td>{m.label}</td>'
                    f'<td style="color:{color};font-weight:600">{m.text}</td>'
                    f'<td style="color:#888">{m.bound}</td></tr>')
    rev = "" if revision is None else f' data-revision="{revision}"'
    # Fixed layout with wrapping cells: long bounds wrap inside the panel instead of being clipped at its edge.
    return (f'<table class="ctubes-metrics"{rev} style="font-size:12px;width:100%;table-layout:fixed;'
            f'overflow-wrap:anywhere">' + "".join(rows) + "</table>"
            + ("" if revision is None else f'<div class="ctubes-revision" style="font-size:10px;color:#888">'
               f"revision {revision}</div>"))
