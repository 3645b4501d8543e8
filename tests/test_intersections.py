"""Self-intersection check: exact narrow phase, broad phase equal to brute force, tube adjacency."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ctubes
from ctubes.core.intersections import (
    _penetrate,
    quad_location,
    quad_mesh_intersections,
    self_intersections,
    tube_intersections,
)
from ctubes.errors import InvalidInputError

SQUARE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)


def _pierce(x: float, y: float, half: float = 0.3, angle: float = 0.0) -> np.ndarray:
    """A vertical square through (x, y), rotated about z: it pierces SQUARE iff it reaches into it."""
    d = np.array([np.cos(angle), np.sin(angle), 0.0]) * half
    c = np.array([x, y, 0.0])
    return np.array([c - d + [0, 0, -1], c + d + [0, 0, -1], c + d + [0, 0, 1], c - d + [0, 0, 1]])


def _brute_force(points, quads, adjacency_ids):
    """Narrow phase on every non-adjacent pair, no broad phase."""
    Q = points[quads]
    ids = adjacency_ids[quads]
    a, b = np.triu_indices(len(quads), 1)
    shared = (ids[a][:, :, None] == ids[b][:, None, :]).any(axis=(1, 2))
    a, b = a[~shared], b[~shared]
    eps = np.full(len(a), 1e-12 * np.linalg.norm(np.ptp(points, axis=0)))
    hit = _penetrate(Q[a], Q[b], eps)
    return {(int(i), int(j)) for i, j in zip(a[hit], b[hit], strict=True)}


def test_crossing_and_separate_squares():
    pts = np.vstack([SQUARE, _pierce(0.5, 0.5), _pierce(3.0, 0.5)])
    pairs = quad_mesh_intersections(pts, [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]])
    assert pairs.tolist() == [[0, 1]]


def test_squares_sharing_an_edge_are_adjacent_not_intersecting():
    folded = np.array([[1, 0, 0], [2, 0, 0.5], [2, 1, 0.5], [1, 1, 0]], float)
    pts = np.vstack([SQUARE, folded])  # duplicated points, welded by position
    assert len(quad_mesh_intersections(pts, [[0, 1, 2, 3], [4, 5, 6, 7]])) == 0


def test_touching_only_at_boundary_is_not_reported():
    # A vertical square standing on the edge y = 0 of SQUARE, not sharing its vertices.
    standing = np.array([[0.2, 0, 0], [0.8, 0, 0], [0.8, 0, 1], [0.2, 0, 1]], float)
    assert len(quad_mesh_intersections(np.vstack([SQUARE, standing]), [[0, 1, 2, 3], [4, 5, 6, 7]])) == 0
    # Standing in the middle, or pushed through, it is reported.
    for z in (0.0, -0.3):
        inner = standing + [0, 0.5, z]
        assert len(quad_mesh_intersections(np.vstack([SQUARE, inner]), [[0, 1, 2, 3], [4, 5, 6, 7]])) == 1


def test_quad_through_a_corner_is_reported():
    through = _pierce(0.0, 0.0, 0.3, 1.0)  # its plane contains the corner (0, 0, 0) of SQUARE
    assert len(quad_mesh_intersections(np.vstack([SQUARE, through]), [[0, 1, 2, 3], [4, 5, 6, 7]])) == 1


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-0.5, 1.5), y=st.floats(-0.5, 1.5), angle=st.floats(0, np.pi),
       rot=st.lists(st.floats(-3, 3), min_size=3, max_size=3), shift=st.lists(st.floats(-5, 5), min_size=3,
                                                                               max_size=3),
       scale=st.floats(0.01, 100.0))
def test_piercing_square_matches_analytic_answer_under_similarity(x, y, angle, rot, shift, scale):
    pierce = _pierce(x, y, 0.3, angle)
    # The vertical square meets z = 0 in the segment c +- d; it hits SQUARE iff that segment
    # meets the open unit square (clip the segment against [0, 1]^2).
    c, d = pierce[0, :2] + (pierce[1, :2] - pierce[0, :2]) / 2, (pierce[1, :2] - pierce[0, :2]) / 2
    s = np.linspace(-1, 1, 20001)
    seg = c + s[:, None] * d
    margin = 1e-6
    inside = ((seg > margin) & (seg < 1 - margin)).all(axis=1)
    near = ((seg > -margin) & (seg < 1 + margin)).all(axis=1)
    if inside.any() == near.any():  # skip configurations within 1e-6 of touching
        expected = bool(inside.any())
        from scipy.spatial.transform import Rotation

        R = Rotation.from_rotvec(rot).as_matrix()
        pts = (np.vstack([SQUARE, pierce]) @ R.T) * scale + shift
        got = quad_mesh_intersections(pts, [[0, 1, 2, 3], [5, 6, 7, 4]])
        assert (len(got) == 1) == expected


def test_broad_phase_equals_brute_force_on_a_self_intersecting_tube():
    X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 12), 60, closed=True)
    tube = ctubes.build_tube(X, ctubes.regular_polygon(4, 1.0))
    M, N, _ = tube.vertices.shape
    faces, _ = ctubes.strip_faces(M, N, True)
    pts = tube.vertices.reshape(-1, 3)
    from ctubes.core.intersections import _seam_ids

    ids = _seam_ids(tube.vertices, 1e-3)
    expected = _brute_force(pts, faces, ids)
    got = set(self_intersections(tube))
    assert len(expected) > 20
    assert got == expected


def test_thin_trefoil_is_clean_and_fat_trefoil_intersects_where_the_knot_crosses():
    X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 199, closed=True)
    assert self_intersections(ctubes.build_tube(X, ctubes.regular_polygon(4, 0.3))) == []
    pairs = self_intersections(ctubes.build_tube(X, ctubes.regular_polygon(4, 0.8)))
    assert pairs
    for a, b in pairs:  # far apart along the directrix: a crossing of the knot, not a local fold
        ja, jb = quad_location(a, 199)[1], quad_location(b, 199)[1]
        assert min(abs(ja - jb), 198 - abs(ja - jb)) > 20


def test_exactly_closed_tube_has_no_seam_intersection():
    X = ctubes.sample_curve("circle", 64)
    X = np.vstack([X, X[:1]])
    tube = ctubes.build_tube(X, ctubes.regular_polygon(5, 0.3))
    assert self_intersections(tube) == []
    # Without the seam identification, the end rings are separate vertices but only touch.
    assert self_intersections(tube.vertices, True, seam_tol=0.0) == []


def test_two_tubes():
    X = np.c_[np.linspace(-1, 1, 21), np.zeros(21), np.zeros(21)]
    Y = np.c_[np.full(21, 0.033), np.linspace(-1, 1, 21), np.full(21, 0.021)]
    profile = ctubes.regular_polygon(4, 0.2)
    a, b = ctubes.build_tube(X, profile), ctubes.build_tube(Y, profile)
    far = ctubes.build_tube(Y + [0, 0, 5], profile)
    assert tube_intersections([a, far]) == []
    hits = tube_intersections([a, b])
    assert hits and all(ta == 0 and tb == 1 for (ta, _), (tb, _) in hits)
    assert self_intersections(a) == [] and self_intersections(b) == []


def test_validation():
    with pytest.raises(InvalidInputError, match="closed_generatrix"):
        self_intersections(np.zeros((3, 4, 3)))
    with pytest.raises(InvalidInputError, match="quads"):
        quad_mesh_intersections(SQUARE, [[0, 1, 2, 9]])
    with pytest.raises(InvalidInputError, match="points"):
        quad_mesh_intersections(SQUARE[:, :2], [[0, 1, 2, 3]])


def test_network_tube_uses_its_graph_faces():
    from ctubes.variants.line_network import build_network_tube, hollow_beam_profile

    X = np.c_[np.linspace(0, 2, 30), np.zeros(30), np.zeros(30)]
    profile, edges = hollow_beam_profile(4, 0.3, 0.15)
    assert self_intersections(build_network_tube(X, profile, edges)) == []
    # An outer diagonal through an inner square turned by 45 degrees cuts through two of its strips.
    outer, inner = ctubes.regular_polygon(4, 0.3, np.pi / 4), ctubes.regular_polygon(4, 0.15)
    ring = [[0, 1], [1, 2], [2, 3], [3, 0]]
    graph = ring + [[u + 4, v + 4] for u, v in ring] + [[0, 2]]
    pairs = self_intersections(build_network_tube(X, np.vstack([outer, inner]), graph))
    hit = {quad_location(q, 30)[0] for pair in pairs for q in pair}
    assert hit == {8, 4, 6}  # the diagonal's strip and the two inner strips it crosses
