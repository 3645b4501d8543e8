"""fabrication.geometry and fabrication.overlap on shapely: the edge cases the fabrication code relies on."""

import numpy as np
import shapely

from ctubes.fabrication.geometry import boxes_inside, offset_polygon, segments_cross
from ctubes.fabrication.overlap import folded_quads, self_overlaps


def _brute_cross(p0, p1, q0, q1):
    """Touching counts: the closed segments share a point (orientation tests, exact on half-integer points)."""
    def orient(a, b, c):
        return np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    def on(a, b, c):  # c on the segment a b, given the three are collinear
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    def meet(a, b, c, d):
        o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
        if o1 * o2 < 0 and o3 * o4 < 0:
            return True
        return bool((o1 == 0 and on(a, b, c)) or (o2 == 0 and on(a, b, d)) or (o3 == 0 and on(c, d, a))
                    or (o4 == 0 and on(c, d, b)))

    return np.array([[meet(a, b, c, d) for c, d in zip(q0, q1, strict=True)] for a, b in zip(p0, p1, strict=True)])


def test_segments_cross_small_and_tree_paths_agree_with_touching_and_points():
    rng = np.random.default_rng(3)
    # Grid points: shared ends, T junctions, collinear overlaps and zero-length segments are common.
    pts = np.round(rng.uniform(0, 4, size=(60, 2, 2)) * 2) / 2
    p0, p1, q0, q1 = pts[:25, 0], pts[:25, 1], pts[25:, 0], pts[25:, 1]
    full = segments_cross(p0, p1, q0, q1)  # 25 x 35 pairs: the STRtree path
    assert np.array_equal(full, _brute_cross(p0, p1, q0, q1))
    small = np.array([segments_cross(p0[k], p1[k], q0, q1)[0] for k in range(25)])  # broadcast path
    assert np.array_equal(small, full) and full.any() and not full.all()


def test_segments_cross_with_eps_ignores_touching_at_ends():
    a0, a1 = [[0.0, 0.0]], [[2.0, 0.0]]
    q0 = [[1.0, -1.0], [1.0, 0.0], [2.0, 0.0], [0.5, 0.0], [1.0, 1e-12]]
    q1 = [[1.0, 1.0], [1.0, 1.0], [3.0, 1.0], [1.5, 0.0], [1.0, 1.0]]
    # a crossing, a T, a shared end, a collinear overlap, a T short of touching by 1e-12
    assert segments_cross(a0, a1, q0, q1, eps=1e-9).tolist() == [[True, False, False, False, False]]
    assert segments_cross(a0, a1, q0, q1).tolist() == [[True, True, True, True, False]]


def test_offset_polygon_is_at_the_distance_and_keeps_orientation():
    L = np.array([[0, 0], [3, 0], [3, 1], [1, 1], [1, 3], [0, 3]], dtype=float)
    for poly in (L, L[::-1]):
        out = offset_polygon(poly, 0.25)
        assert shapely.Polygon(out).exterior.is_ccw == shapely.Polygon(poly).exterior.is_ccw
        assert len(out) == len(poly) and np.isclose(np.linalg.norm(out[0] - poly[0]), 0.25 * np.sqrt(2))
        # every offset edge's midpoint lies 0.25 from the polygon
        mid = 0.5 * (out + np.roll(out, -1, axis=0))
        assert np.allclose(shapely.distance(shapely.Polygon(poly).exterior, shapely.points(mid)), 0.25)
    # a sharp spike is bevelled at the mitre limit instead of reaching far out
    spike = np.array([[0, 0], [10, 0.5], [0, 1]], dtype=float)
    out = offset_polygon(spike, 0.1, limit=4.0)
    assert out[:, 0].max() <= 10 + 4 * 0.1 + 1e-9 and len(out) > 3


def test_boxes_inside_refuses_boxes_touching_the_outline_or_a_cut():
    sq = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    boxes = np.array([sq * 0.25 + 1, sq * 0.25 + 3, sq * 0.25 + [0, 1], sq * 0.25 + 2])
    assert boxes_inside(boxes, sq).tolist() == [True, False, False, True]
    cut = (np.array([[2.5, 2.0]]), np.array([[2.5, 3.5]]))  # crosses the last box only
    assert boxes_inside(boxes, sq, cut).tolist() == [True, False, False, False]


def test_self_overlaps_count_a_folded_quad_by_the_area_it_covers():
    sq = lambda x, y: [[x, y], [x + 1, y], [x + 1, y + 1], [x, y + 1]]  # noqa: E731
    bow = [[0.2, 0.2], [0.8, 0.8], [0.8, 0.2], [0.2, 0.8]]  # a bow tie (folded over) over quad 0
    q = np.array([sq(0, 0), sq(0, 1), sq(0, 2), bow], dtype=float)
    assert folded_quads(q).tolist() == [3]
    assert self_overlaps(q).tolist() == [[0, 3]]  # (2, 3) are neighbours; quad 1 starts above the bow tie
    far = np.array([sq(0, 0), sq(0, 1), sq(0, 2), sq(0, 3), sq(5, 5)], dtype=float)
    assert self_overlaps(far).tolist() == [] and self_overlaps(far, loop=True).tolist() == []
