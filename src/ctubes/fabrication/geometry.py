"""Small planar geometry helpers on plain arrays: areas, containment, intersections, hulls, offsets.

Areas, containment and hulls go through shapely 2's vectorized functions. Segment crossings and the
separating-axis overlap of many triangle pairs stay numpy broadcasts: they are called on thousands of
pairs at once (label boxes against cut lines, quads of a strip), where building a shapely geometry
per segment would cost more than the test itself.
"""

from __future__ import annotations

import numpy as np
import shapely

from ctubes.tolerances import TINY

__all__ = [
    "box_corners", "box_inside", "convex_hull", "extent", "extents", "hull_angles", "min_area_angle", "offset_polygon",
    "points_in_polygon", "polygon_area", "polygon_edges", "segments_cross", "triangles_overlap",
]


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


def points_in_polygon(points, poly) -> np.ndarray:
    """Even-odd containment of ``points (K, 2)`` in the closed polygon ``poly (n, 2)``.

    >>> points_in_polygon([[0.5, 0.5], [2, 0]], [[0, 0], [1, 0], [1, 1], [0, 1]]).tolist()
    [True, False]
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return np.asarray(shapely.contains_xy(shapely.polygons(np.asarray(poly, dtype=float)), pts[:, 0], pts[:, 1]))


def segments_cross(p0, p1, q0, q1, eps: float = 0.0) -> np.ndarray:
    """Whether segments ``p0 p1 (K, 2)`` and ``q0 q1 (L, 2)`` cross: ``(K, L)`` bool.

    Touching within ``eps`` (a length) does not count as crossing when ``eps > 0``;
    with ``eps = 0`` touching counts.

    >>> segments_cross([[0, 0]], [[1, 1]], [[0, 1]], [[1, 0]]).tolist()
    [[True]]
    """
    p0, p1, q0, q1 = (np.asarray(v, dtype=float).reshape(-1, 2) for v in (p0, p1, q0, q1))
    r = (p1 - p0)[:, None, :]
    s = (q1 - q0)[None, :, :]
    qp = q0[None, :, :] - p0[:, None, :]

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    d1 = cross(r, qp)  # side of q0 relative to p
    d2 = cross(r, qp + s)  # side of q1
    d3 = cross(s, -qp)  # side of p0 relative to q (sign flipped consistently with d4)
    d4 = cross(s, p1[:, None, :] - q0[None, :, :])
    lr = np.linalg.norm(r, axis=-1)
    ls = np.linalg.norm(s, axis=-1)
    tol_p = eps * lr
    tol_q = eps * ls
    return ((d1 > tol_p) & (d2 < -tol_p) | (d1 < -tol_p) & (d2 > tol_p)) & (
        (d3 > tol_q) & (d4 < -tol_q) | (d3 < -tol_q) & (d4 > tol_q)) if eps > 0 else (
        (np.sign(d1) * np.sign(d2) <= 0) & (np.sign(d3) * np.sign(d4) <= 0) & _overlap_1d(p0, p1, q0, q1))


def _overlap_1d(p0, p1, q0, q1):
    lo_p, hi_p = np.minimum(p0, p1), np.maximum(p0, p1)
    lo_q, hi_q = np.minimum(q0, q1), np.maximum(q0, q1)
    return np.all((lo_p[:, None, :] <= hi_q[None, :, :]) & (lo_q[None, :, :] <= hi_p[:, None, :]), axis=-1)


def polygon_edges(poly) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points of the edges of a closed polygon ``(n, 2)``."""
    a = np.asarray(poly, dtype=float)
    return a, np.roll(a, -1, axis=0)


def box_corners(center, angle: float, width: float, height: float) -> np.ndarray:
    """Corners ``(4, 2)`` of a rectangle of ``width`` along direction ``angle`` and ``height`` across it."""
    u = np.array([np.cos(angle), np.sin(angle)])
    v = np.array([-u[1], u[0]])
    c = np.asarray(center, dtype=float)
    hw, hh = 0.5 * width, 0.5 * height
    return np.array([c - hw * u - hh * v, c + hw * u - hh * v, c + hw * u + hh * v, c - hw * u + hh * v])


def box_inside(corners, poly, edges=None) -> bool:
    """A rectangle lies inside a simple polygon, touching none of its edges (nor extra ``edges``).

    For a simple polygon this holds exactly when the four corners are inside and
    no polygon vertex lies in the rectangle: an edge crossing the rectangle's
    boundary with both corners inside would need a notch, hence a vertex, within it.

    Parameters
    ----------
    corners : (4, 2) float array
        Rectangle corners in order.
    poly : (n, 2) float array
    edges : tuple of two (E, 2) arrays, optional
        Extra cut segments the box must not touch.

    >>> sq = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    >>> box_inside(sq * 0.5 + 1, sq), box_inside(sq * 0.5 + 3, sq)
    (True, False)
    """
    c = np.asarray(corners, dtype=float)
    p = np.asarray(poly, dtype=float)
    if not points_in_polygon(c, p).all():
        return False
    u, v = c[1] - c[0], c[3] - c[0]
    d = p - c[0]
    a, b = d @ u / (u @ u), d @ v / (v @ v)
    if np.any((a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)):
        return False
    if edges is not None and len(edges[0]):
        c0, c1 = polygon_edges(c)
        if segments_cross(c0, c1, edges[0], edges[1]).any():
            return False
    return True


def convex_hull(points) -> np.ndarray:
    """Counter-clockwise convex hull of ``points (K, 2)``.

    >>> convex_hull([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]]).tolist()
    [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    hull = shapely.convex_hull(shapely.multipoints(pts))
    if hull.geom_type != "Polygon":  # fewer than three points off one line
        return np.unique(pts, axis=0)
    ring = hull.exterior
    v = np.asarray(shapely.get_coordinates(ring))[:-1]
    if not ring.is_ccw:
        v = v[::-1]
    start = np.lexsort((v[:, 1], v[:, 0]))[0]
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
    """Offset a simple closed polygon outward by ``distance`` (inward if negative), mitred joins.

    Miters longer than ``limit * |distance|`` are clipped to that length.

    >>> np.round(offset_polygon([[0, 0], [1, 0], [1, 1], [0, 1]], 0.5), 6).tolist()
    [[-0.5, -0.5], [1.5, -0.5], [1.5, 1.5], [-0.5, 1.5]]
    """
    p = np.asarray(poly, dtype=float)
    if distance == 0:
        return p.copy()
    sign = 1.0 if polygon_area(p) > 0 else -1.0
    e_in = p - np.roll(p, 1, axis=0)
    e_out = np.roll(p, -1, axis=0) - p
    e_in /= np.maximum(np.linalg.norm(e_in, axis=1, keepdims=True), TINY)
    e_out /= np.maximum(np.linalg.norm(e_out, axis=1, keepdims=True), TINY)
    # Outward normal of a counter-clockwise polygon's edge (x, y) is (y, -x).
    n_in = sign * np.stack([e_in[:, 1], -e_in[:, 0]], axis=1)
    n_out = sign * np.stack([e_out[:, 1], -e_out[:, 0]], axis=1)
    bis = n_in + n_out
    norm = np.linalg.norm(bis, axis=1, keepdims=True)
    bis = np.where(norm > 1e-12, bis / np.maximum(norm, TINY), n_out)
    cos_half = np.clip(np.sum(bis * n_out, axis=1, keepdims=True), 1.0 / limit, 1.0)
    return p + distance * bis / cos_half


def triangles_overlap(A, B, eps: float = 0.0) -> np.ndarray:
    """Whether triangles ``A (K, 3, 2)`` and ``B (K, 3, 2)`` overlap by more than ``eps`` (separating axes)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    separated = np.zeros(len(A), dtype=bool)
    for T in (A, B):
        for k in range(3):
            e = T[:, (k + 1) % 3] - T[:, k]
            n = np.stack([-e[:, 1], e[:, 0]], axis=1)
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), TINY)
            pa = np.einsum("kvd,kd->kv", A, n)
            pb = np.einsum("kvd,kd->kv", B, n)
            separated |= (pa.max(axis=1) <= pb.min(axis=1) + eps) | (pb.max(axis=1) <= pa.min(axis=1) + eps)
    return ~separated
