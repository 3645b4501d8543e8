"""Small planar geometry helpers on plain arrays: areas, containment, intersections, hulls, offsets.

Everything polygonal goes through shapely 2's vectorized functions (GEOS): arrays in, arrays out,
one shapely call per batch rather than one per polygon. Many-against-many tests (label boxes
against cut lines, long lists of segments) take their candidate pairs from an ``STRtree``, so
they cost what the pairs that meet cost, not the product of the counts.
"""

from __future__ import annotations

import numpy as np
import shapely

__all__ = [
    "box_corners", "box_inside", "boxes_inside", "convex_hull", "extent", "extents", "hull_angles", "min_area_angle",
    "offset_polygon", "points_in_polygon", "polygon_area", "prepared_polygon", "segments_cross",
]

#: Below this many segment pairs :func:`segments_cross` tests every pair; above it, the pairs an STRtree finds.
_TREE_PAIRS = 256


def polygon_area(poly) -> float:
    """Signed area of a closed polygon ``(n, 2)`` (positive when counter-clockwise).

    >>> polygon_area([[0, 0], [2, 0], [2, 1], [0, 1]])
    2.0
    """
    p = np.asarray(poly, dtype=float)
    if len(p) < 3:
        return 0.0
    ring = shapely.linearrings(p)
    return float(shapely.area(shapely.polygons(ring))) * (1.0 if shapely.is_ccw(ring) else -1.0)


def prepared_polygon(poly) -> shapely.Polygon:
    """The closed polygon ``poly (n, 2)`` as a prepared shapely polygon, for many containment tests."""
    g = shapely.polygons(np.asarray(poly, dtype=float))
    shapely.prepare(g)
    return g


def points_in_polygon(points, poly) -> np.ndarray:
    """Which of ``points (K, 2)`` lie inside the closed polygon ``poly`` (``(n, 2)``, or a shapely polygon).

    Points on the boundary are outside.

    >>> points_in_polygon([[0.5, 0.5], [2, 0]], [[0, 0], [1, 0], [1, 1], [0, 1]]).tolist()
    [True, False]
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    g = poly if isinstance(poly, shapely.Geometry) else shapely.polygons(np.asarray(poly, dtype=float))
    return np.asarray(shapely.contains_xy(g, pts[:, 0], pts[:, 1]))


def _segments(a, b) -> np.ndarray:
    """Line strings ``a[k] -> b[k]`` for ``a, b (K, 2)``; a point where ``a[k] == b[k]``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    dot = (a == b).all(axis=1)
    if dot.any():  # GEOS takes a zero-length line string for invalid and meets nothing
        lines[dot] = shapely.points(a[dot])
    return lines


def segments_cross(p0, p1, q0, q1, eps: float = 0.0) -> np.ndarray:
    """Whether segments ``p0 p1 (K, 2)`` and ``q0 q1 (L, 2)`` cross: ``(K, L)`` bool.

    With ``eps = 0`` touching counts. With ``eps > 0`` (a length) it does not: two segments
    that meet where an end point of one lies within ``eps`` of the other (a shared vertex, a
    T, collinear overlap) only touch.

    >>> segments_cross([[0, 0]], [[1, 1]], [[0, 1], [1, 1]], [[1, 0], [2, 0]]).tolist()
    [[True, True]]
    >>> segments_cross([[0, 0]], [[1, 1]], [[0, 1], [1, 1]], [[1, 0], [2, 0]], eps=1e-9).tolist()
    [[True, False]]
    """
    p0, p1, q0, q1 = (np.asarray(v, dtype=float).reshape(-1, 2) for v in (p0, p1, q0, q1))
    out = np.zeros((len(p0), len(q0)), dtype=bool)
    if not out.size:
        return out
    a, b = _segments(p0, p1), _segments(q0, q1)
    if out.size <= _TREE_PAIRS:
        i, j = np.nonzero(shapely.intersects(a[:, None], b[None, :]))
    else:
        i, j = shapely.STRtree(b).query(a, predicate="intersects")
    if eps > 0 and len(i):
        # An end point within eps of the other segment: the pair touches there rather than crossing.
        ends = shapely.points(np.concatenate([p0[i], p1[i], q0[j], q1[j]]))
        touch = shapely.dwithin(ends, np.concatenate([b[j], b[j], a[i], a[i]]), eps).reshape(4, -1).any(axis=0)
        i, j = i[~touch], j[~touch]
    out[i, j] = True
    return out


def box_corners(center, angle: float, width: float, height: float) -> np.ndarray:
    """Corners ``(4, 2)`` of a rectangle of ``width`` along direction ``angle`` and ``height`` across it."""
    u = np.array([np.cos(angle), np.sin(angle)])
    v = np.array([-u[1], u[0]])
    c = np.asarray(center, dtype=float)
    hw, hh = 0.5 * width, 0.5 * height
    return np.array([c - hw * u - hh * v, c + hw * u - hh * v, c + hw * u + hh * v, c - hw * u + hh * v])


def boxes_inside(corners, poly, edges=None) -> np.ndarray:
    """Which rectangles ``corners (T, 4, 2)`` lie inside the polygon ``poly (n, 2)``, touching none of its edges.

    Nor may a rectangle's sides touch the extra cut segments ``edges`` (a pair of ``(E, 2)`` arrays).

    Returns
    -------
    (T,) bool array

    >>> sq = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    >>> boxes_inside(np.array([sq * 0.5 + 1, sq * 0.5 + 3]), sq).tolist()
    [True, False]
    """
    c = np.asarray(corners, dtype=float).reshape(-1, 4, 2)
    ok = shapely.contains_properly(shapely.polygons(np.asarray(poly, dtype=float)), shapely.polygons(c))
    if edges is not None and len(edges[0]) and ok.any():
        sides = shapely.linearrings(c[ok])
        hit = shapely.STRtree(_segments(*edges)).query(sides, predicate="intersects")[0]
        ok[np.flatnonzero(ok)[np.unique(hit)]] = False
    return ok


def box_inside(corners, poly, edges=None) -> bool:
    """:func:`boxes_inside` for one rectangle ``corners (4, 2)``.

    >>> sq = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    >>> box_inside(sq * 0.5 + 1, sq), box_inside(sq * 0.5 + 3, sq)
    (True, False)
    """
    return bool(boxes_inside(np.asarray(corners, dtype=float)[None], poly, edges)[0])


def convex_hull(points) -> np.ndarray:
    """Counter-clockwise convex hull of ``points (K, 2)``.

    >>> convex_hull([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]]).tolist()
    [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    hull = shapely.convex_hull(shapely.multipoints(pts))
    if hull.geom_type != "Polygon":  # fewer than three points off one line
        return np.unique(pts, axis=0)
    return _ccw_ring(hull.exterior, None)


def _ccw_ring(ring, near) -> np.ndarray:
    """The vertices of ``ring`` counter-clockwise (not repeating the first).

    Starting at the one nearest ``near (2,)``, or without it at the lowest-x (then lowest-y) one.
    """
    v = np.asarray(shapely.get_coordinates(ring))[:-1]
    if not ring.is_ccw:
        v = v[::-1]
    start = int(np.argmin(np.sum((v - near) ** 2, axis=1))) if near is not None else \
        int(np.lexsort((v[:, 1], v[:, 0]))[0])
    return np.roll(v, -start, axis=0)


def extent(points, angle: float) -> tuple[float, float]:
    """Width and height of the axis-aligned box of ``points`` after rotating them by ``-angle``."""
    w, h = extents(points, np.array([angle]))
    return float(w[0]), float(h[0])


def extents(points, angles) -> tuple[np.ndarray, np.ndarray]:
    """Widths and heights ``(K,)`` of the boxes of ``points`` rotated by ``-angles (K,)``."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    a = np.asarray(angles, dtype=float)
    c, s = np.cos(a), np.sin(a)
    x = p[:, :1] * c + p[:, 1:] * s
    y = -p[:, :1] * s + p[:, 1:] * c
    return np.ptp(x, axis=0), np.ptp(y, axis=0)


def hull_angles(hull) -> np.ndarray:
    """Directions of the hull's edges: the candidate orientations of a smallest enclosing rectangle."""
    h = np.asarray(hull, dtype=float)
    if len(h) < 2:
        return np.zeros(1)
    e = np.roll(h, -1, axis=0) - h
    return np.mod(np.arctan2(e[:, 1], e[:, 0]), np.pi / 2)


def min_area_angle(points) -> float:
    """Rotation that aligns the smallest-area enclosing rectangle's long side with x.

    Returns the angle ``a`` such that ``rotate(points, -a)`` has its bounding box of least area,
    longest along x.

    >>> round(float(np.degrees(min_area_angle([[0, 0], [2, 2], [1.9, 2.1], [-0.1, 0.1]]))), 6)
    45.0
    """
    hull = convex_hull(points)
    angles = hull_angles(hull)
    w, h = extents(hull, angles)
    k = int(np.argmin(w * h))
    return float(angles[k] if w[k] >= h[k] else angles[k] + np.pi / 2)


def offset_polygon(poly, distance: float, limit: float = 4.0) -> np.ndarray:
    """Offset a simple closed polygon ``(n, 2)`` outward by ``distance`` (inward if negative), mitred joins.

    A corner whose mitre would reach further than ``limit * |distance|`` is bevelled there
    (shapely's ``buffer``, ``join_style="mitre"``). The result keeps the polygon's orientation
    and starts at the corner nearest the first vertex; it has no vertex where the input has
    collinear ones, and where an inward offset splits the polygon only its largest piece is kept.

    >>> np.round(offset_polygon([[0, 0], [1, 0], [1, 1], [0, 1]], 0.5), 6).tolist()
    [[-0.5, -0.5], [1.5, -0.5], [1.5, 1.5], [-0.5, 1.5]]
    """
    p = np.asarray(poly, dtype=float)
    if distance == 0:
        return p.copy()
    grown = shapely.buffer(shapely.polygons(p), distance, join_style="mitre", mitre_limit=limit)
    if grown.is_empty:
        return np.zeros((0, 2))
    if grown.geom_type != "Polygon":
        pieces = shapely.get_parts(grown)
        grown = pieces[int(np.argmax(shapely.area(pieces)))]
    v = _ccw_ring(grown.exterior, p[0])
    if polygon_area(p) < 0:
        v = np.roll(v[::-1], 1, axis=0)
    return v
