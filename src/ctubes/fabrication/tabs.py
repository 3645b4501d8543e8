"""Glue tabs and stitching holes along the glued edges of a segment."""

from __future__ import annotations

import numpy as np
import shapely

from ctubes.fabrication.geometry import points_in_polygon
from ctubes.tolerances import TINY

__all__ = [
    "body_edges", "hole_positions", "role_carriers", "runs", "tab_carriers", "tab_is_clear", "tab_path_is_clear",
    "slit_shape", "tab_polygon", "zipper_necks", "zipper_slit", "zipper_tab",
]


def tab_carriers(quad_strip, quad_j, side: int, num_strips: int, N: int, closed_generatrix: bool,
                 tab_quads: int, tab_side: str) -> np.ndarray:
    """Which quads carry a tab on ``side`` (0: side A = gluing curve ``s``, 1: side B = curve ``s + 1``).

    ``one_sided`` puts every tab on side B (so each glued edge has tabs on exactly one part);
    ``alternate`` switches part every ``tab_quads`` quads along the gluing curve, the same way
    on both parts so that the tabs of one meet the plain edge of the other.

    Returns
    -------
    (n,) bool array
    """
    s = np.asarray(quad_strip)
    glued = np.ones(len(s), dtype=bool) if closed_generatrix else (s > 0 if side == 0 else s + 1 < num_strips)
    if tab_side == "one_sided":
        return glued & (side == 1)
    group = np.asarray(quad_j) // tab_quads
    # Gluing curve g: even groups on strip g - 1's side B, odd groups on strip g's side A.
    return glued & ((group % 2 == 0) if side == 1 else (group % 2 == 1))


def role_carriers(quad_j, tabbed, first, tab_quads: int, tab_side: str) -> np.ndarray:
    """Which quads carry a tab on one side, from each quad's role on its gluing curve.

    The general form of :func:`tab_carriers` (any generatrix graph, see
    :mod:`ctubes.fabrication.topology`): ``tabbed`` marks quads glued to exactly one
    partner, ``first`` those that are their curve's first part.

    Parameters
    ----------
    quad_j : (n,) int array
    tabbed, first : (n,) bool arrays
    tab_quads : int
    tab_side : {"alternate", "one_sided"}

    Returns
    -------
    (n,) bool array

    Examples
    --------
    >>> role_carriers(np.arange(4), np.ones(4, bool), np.ones(4, bool), 2, "alternate").tolist()
    [True, True, False, False]
    """
    tabbed = np.asarray(tabbed, dtype=bool)
    first = np.asarray(first, dtype=bool)
    if tab_side == "one_sided":
        return tabbed & first
    even = (np.asarray(quad_j) // tab_quads) % 2 == 0
    return tabbed & np.where(first, even, ~even)


def runs(mask) -> list[tuple[int, int]]:
    """Maximal runs ``[a, b)`` of True in a 1-D bool array.

    >>> runs(np.array([0, 1, 1, 0, 1], dtype=bool))
    [(1, 3), (4, 5)]
    """
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(int))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def tab_polygon(base, inward, width: float, angle_deg: float):
    """Outer corners of a trapezoidal tab on the polyline ``base (k, 2)``.

    Returns ``(o0, o1)``, the corners next to ``base[0]`` and ``base[-1]``, or None when the
    edge is too short for the slanted ends.
    """
    c = base[-1] - base[0]
    L = float(np.hypot(*c))
    if L <= 1e-12:
        return None
    inset = width / np.tan(np.radians(angle_deg))
    if 2 * inset >= 0.9 * L:
        return None  # checked first: most retries on short edges end here
    t = c / L
    n = np.array([t[1], -t[0]])
    if np.dot(n, inward) > 0:
        n = -n
    # The tab's outer edge sits ``width`` beyond the farthest outward bulge of the base.
    bulge = max(float(np.max((base - base[0]) @ n)), 0.0)
    o0 = base[0] + (width + bulge) * n + (inset + bulge / np.tan(np.radians(angle_deg))) * t
    o1 = base[-1] + (width + bulge) * n - (inset + bulge / np.tan(np.radians(angle_deg))) * t
    if np.dot(o1 - o0, t) <= 0:
        return None
    return o0, o1


def _along(base, inward, s_at):
    """Points of the polyline ``base`` at arc lengths ``s_at`` and the unit outward normals of their edges."""
    step = np.linalg.norm(np.diff(base, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    k = np.clip(np.searchsorted(arc, s_at, side="right") - 1, 0, len(step) - 1)
    f = (np.asarray(s_at) - arc[k]) / np.maximum(step[k], TINY)
    p = base[k] + f[:, None] * (base[k + 1] - base[k])
    t = (base[k + 1] - base[k]) / np.maximum(step[k], TINY)[:, None]
    n = np.stack([t[:, 1], -t[:, 0]], axis=1)
    n *= np.where(n @ np.asarray(inward) > 0, -1.0, 1.0)[:, None]
    return p, n, float(arc[-1])


def zipper_necks(base, inward, height: float):
    """Where a zipper tab's neck is narrowest: ``height / 2`` out from the edge ``base``, a quarter of the way in.

    Each end of the neck sits over the middle of the edge segment that holds the point a
    quarter (three quarters) of the way along ``base``, ``height / 2`` out along that segment's
    normal (over the quarter points themselves when one segment holds both). Over the middle
    of a segment the nearest point of the edge is that middle, on either side of the edge,
    however the edge bends at its vertices; the partner's :func:`zipper_slit` is the same
    construction mirrored into the partner, so the neck and its slit sit over the same point of
    the gluing curve, as far out as in.

    Returns
    -------
    (2, 2) float array (the neck's ends) and the edge length, or None when the edge is too short.
    """
    base = np.asarray(base, dtype=float)
    step = np.linalg.norm(np.diff(base, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    L = float(arc[-1])
    if L < 2.0 * height or L <= 1e-12:
        return None
    k0 = min(int(np.searchsorted(arc, 0.25 * L, side="right")) - 1, len(step) - 1)
    k1 = max(int(np.searchsorted(arc, 0.75 * L, side="left")) - 1, 0)
    at = np.array([0.25 * L, 0.75 * L]) if k0 >= k1 else 0.5 * (arc[[k0, k1]] + arc[[k0 + 1, k1 + 1]])
    p, n, _ = _along(base, inward, at)
    return p + 0.5 * height * n, L


def zipper_tab(base, inward, height: float):
    """Outer points of an interlocking zipper tab on ``base``: a neck, then a barbed head.

    Along the neck's line (``t``, from one end of the neck to the other, ``W`` long, ``n``
    outward) the tab runs from ``base[0]`` to the neck (:func:`zipper_necks`), back to a barb
    ``W/4`` wider, up ``h/2`` to the head's top ``W/8`` in ... symmetric ... to ``base[-1]``; its
    head (half as wide again as the neck) goes through the partner's :func:`zipper_slit` and the
    barbs hold it.

    Returns
    -------
    (6, 2) float array, or None when the edge is too short.

    Examples
    --------
    >>> base = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    >>> zipper_tab(base, np.array([0.0, 1.0]), 4.0)[[0, -1]].tolist()
    [[5.0, -2.0], [15.0, -2.0]]
    """
    necks = zipper_necks(base, inward, height)
    if necks is None:
        return None
    (a, b), _ = necks
    W = float(np.hypot(*(b - a)))
    t = (b - a) / max(W, TINY)
    n = np.array([t[1], -t[0]])
    if np.dot(n, inward) > 0:
        n = -n
    f, e, up = 0.25 * W, 0.125 * W, 0.5 * height * n
    return np.array([a, a - f * t, a + e * t + up, b - e * t + up, b + f * t, b])


def zipper_slit(base, inward, height: float):
    """The slit ``(2, 2)`` that takes the partner's zipper tab: its neck, mirrored ``h/2`` into this part.

    Examples
    --------
    >>> base = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    >>> zipper_slit(base, np.array([0.0, 1.0]), 4.0).tolist()
    [[5.0, 2.0], [15.0, 2.0]]
    """
    necks = zipper_necks(base, -np.asarray(inward, dtype=float), height)
    return None if necks is None else necks[0]


def slit_shape(slit, width: float) -> np.ndarray:
    """A slit as cut: the line itself, or for ``width > 0`` a closed ``width``-wide rectangle (first point repeated).

    >>> slit_shape(np.array([[0.0, 0.0], [4.0, 0.0]]), 1.0)[:, 1].tolist()
    [-0.5, -0.5, 0.5, 0.5, -0.5]
    """
    slit = np.asarray(slit, dtype=float)
    if width <= 0:
        return slit
    t = slit[1] - slit[0]
    t = t / max(float(np.hypot(*t)), TINY)
    n = 0.5 * width * np.array([-t[1], t[0]])
    return np.array([slit[0] - n, slit[1] - n, slit[1] + n, slit[0] + n, slit[0] - n])


def tab_is_clear(base, o0, o1, body, others, body_path=None) -> bool:
    """A trapezoid tab with corners ``o0, o1`` on ``base`` crosses neither the body nor another tab.

    See :func:`tab_path_is_clear`.
    """
    return tab_path_is_clear(base, np.array([o0, o1]), body, others, body_path)


def body_edges(body) -> tuple:
    """A part's body outline for :func:`tab_path_is_clear`, prepared once per part.

    Returns
    -------
    ring : shapely.LinearRing
        The outline (prepared).
    size : float
        The body's largest extent.
    """
    a = np.asarray(body, dtype=float)
    ring = shapely.linearrings(a)
    shapely.prepare(ring)
    return ring, max(float(np.ptp(a, axis=0).max()), TINY)


def tab_path_is_clear(base, outer, body, others, body_path=None, edges=None) -> bool:
    """A tab ``base[0] -> outer -> base[-1]`` crosses neither the body nor another tab.

    Parameters
    ----------
    base : (k, 2) float array
    outer : (p, 2) float array
        The tab's points off the edge, in order.
    body : (P, 2) float array
        The part's strip outline.
    others : list of (Q, 2) float arrays
        Tabs already on the part.
    body_path : shapely.Polygon, optional
        ``prepared_polygon(body)`` (:mod:`ctubes.fabrication.geometry`), to skip rebuilding it for every tab.
    edges : tuple, optional
        ``body_edges(body)``, likewise.
    """
    outer = np.asarray(outer, dtype=float)
    path = np.concatenate([base[:1], outer, base[-1:]])
    # The tab must not cross itself: on a sharply bent edge a zipper tab's barb can reach back over its neck.
    if not shapely.is_simple(shapely.linestrings(path)):
        return False
    probe = np.concatenate([outer, 0.5 * (outer[:-1] + outer[1:])])
    if points_in_polygon(probe, body if body_path is None else body_path).any():
        return False
    ring, size = body_edges(body) if edges is None else edges
    # Only the base's own end points may touch the body: the two legs from there stop eps short of them.
    eps = 1e-9 * size
    legs = np.array([path[:2], path[-1:-3:-1]])
    d = legs[:, 1] - legs[:, 0]
    legs[:, 0] += eps * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), TINY)
    parts = list(shapely.linestrings(legs)) + ([shapely.linestrings(outer)] if len(outer) > 1 else [])
    if shapely.intersects(ring, parts).any():
        return False
    lo, hi = path.min(axis=0), path.max(axis=0)
    near = [q for q in map(np.asarray, others) if not ((q.max(axis=0) < lo).any() or (q.min(axis=0) > hi).any())]
    if near:
        # Tabs may share a corner with another (at a common base end) but not overlap it.
        tab = shapely.polygons(np.concatenate([path, base[::-1][1:-1]]))
        if shapely.relate_pattern(tab, [shapely.polygons(q) for q in near], "T********").any():
            return False
    return True


def hole_positions(side_points, arc_start: float, arc_step, spacing: float, inset: float, inward,
                   margin: float) -> np.ndarray:
    """Stitching holes along a segment side at gluing-curve arc lengths ``spacing * (m + 1/2)``.

    Both parts glued along a gluing curve measure its length from the tube's start, so their
    holes land on the same 3D points.

    Parameters
    ----------
    side_points : (n + 1, 2) float array
        Flat side polyline.
    arc_start : (n,) float array
        3D arc length (drawing units) of the gluing curve at each edge's start.
    arc_step : (n,) float array
        Length of each edge.
    spacing, inset : float
    inward : (n + 1, 2) float array
        Unit vectors into the part at each side point.
    margin : float
        Holes closer than this to either end of the segment (along the side) are dropped.

    Returns
    -------
    points : (H, 2) float array
    index : (H,) int array
        ``m`` of each hole: the same gluing-curve position on both parts.
    edge : (H,) int array
        The side edge each hole is on.
    """
    out, index, edges = [], [], []
    local = np.concatenate([[0.0], np.cumsum(arc_step)])
    total = local[-1]
    for k in range(len(arc_step)):
        a, L = arc_start[k], arc_step[k]
        m0 = int(np.ceil(a / spacing - 0.5))
        for m in range(m0, m0 + int(L / spacing) + 2):
            pos = spacing * (m + 0.5)
            if not (a <= pos < a + L):
                continue
            f = (pos - a) / L
            s_local = local[k] + f * L
            if s_local < margin or s_local > total - margin:
                continue
            p = (1 - f) * side_points[k] + f * side_points[k + 1]
            u = (1 - f) * inward[k] + f * inward[k + 1]
            u = u / max(np.hypot(*u), TINY)
            out.append(p + inset * u)
            index.append(m)
            edges.append(k)
    return np.array(out).reshape(-1, 2), np.array(index, dtype=int), np.array(edges, dtype=int)
