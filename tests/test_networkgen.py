"""Line-network generatrices (Fig. 20): graph sweeps, non-manifold meshing, OBJ round trip, unrolling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ctubes
from ctubes.core.intersections import quad_mesh_intersections
from ctubes.errors import InvalidInputError
from ctubes.io.mesh import read_obj_groups
from ctubes.variants.line_network import (
    build_network_tube,
    hollow_beam_profile,
    network_faces,
    network_strips,
    unroll_network,
    validate_edges,
    vertex_degrees,
    write_network_obj,
)

X_TREFOIL = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 160, closed=True)


def test_polygon_graph_reproduces_the_ordinary_tube():
    profile = ctubes.regular_polygon(5, 0.3)
    edges = [(i, (i + 1) % 5) for i in range(5)]
    net = build_network_tube(X_TREFOIL, profile, edges)
    tube = ctubes.build_tube(X_TREFOIL, profile)
    np.testing.assert_array_equal(net.vertices, tube.vertices)
    np.testing.assert_array_equal(net.faces()[0], tube.faces()[0])
    np.testing.assert_array_equal(net.strips(), tube.strips())


def test_every_tube_carries_its_generatrix_edges_and_one_face_builder_serves_both(tmp_path):
    from ctubes.core.faces import edge_faces, strip_edges
    from ctubes.io.mesh import tube_mesh, write_obj

    tube = ctubes.build_tube(X_TREFOIL[:40], ctubes.regular_polygon(4, 0.3), closed_generatrix=False)
    np.testing.assert_array_equal(tube.generatrix_edges, [[0, 1], [1, 2], [2, 3]])
    np.testing.assert_array_equal(tube.faces()[0], edge_faces(40, 4, strip_edges(4, False))[0])
    profile, edges = hollow_beam_profile(3, 0.3, 0.15)
    net = build_network_tube(X_TREFOIL[:40], profile, edges)
    np.testing.assert_array_equal(net.generatrix_edges, edges)
    points, faces, groups = tube_mesh(net)
    assert len(groups) == net.num_strips == len(edges) and len(faces) == len(edges) * 39
    assert faces[39] == tuple(int(v) for v in edge_faces(40, 6, edges)[0][39])
    write_obj(tmp_path / "net.obj", net)  # the ordinary writer takes a network tube too
    assert sorted(read_obj_groups(tmp_path / "net.obj")[1]) == sorted(g[0] for g in groups)


@pytest.mark.parametrize("supports", ["radial", "zigzag"])
def test_hollow_beam_strips_are_developable_and_non_manifold(supports):
    profile, edges = hollow_beam_profile(4, 0.3, 0.18, supports)
    apex = 1.0 + 0.004 * np.sin(np.linspace(0, 6, len(X_TREFOIL)))
    net = build_network_tube(X_TREFOIL, profile, edges, apex=apex)
    m = net.metrics()
    assert m["max_quad_nonplanarity"] < 1e-10
    assert m["strips"] == (12 if supports == "radial" else 16)
    assert m["max_strips_per_gluing_curve"] == (3 if supports == "radial" else 4)
    assert (net.degrees() >= 3).all()
    # Strips of different layers only meet along shared gluing curves.
    faces, _ = net.faces()
    assert len(quad_mesh_intersections(net.vertices.reshape(-1, 3), faces)) == 0


def test_obj_round_trip_keeps_shared_vertices(tmp_path):
    profile, edges = hollow_beam_profile(3, 0.3, 0.15)
    net = build_network_tube(X_TREFOIL[:60], profile, edges)
    path = tmp_path / "beam.obj"
    write_network_obj(path, net)
    points, groups = read_obj_groups(path)
    strip_groups = sorted(g for g in groups if g.startswith("strip_"))
    assert len(strip_groups) == net.num_strips == 9
    np.testing.assert_allclose(points[: net.M * net.N], net.vertices.reshape(-1, 3), atol=1e-10)
    # An outer corner's gluing curve is one set of vertices used by three strips.
    users = {g: {v for f in groups[g] for v in f} for g in strip_groups}
    corner = set(range(0, net.M * net.N, net.N))  # gluing curve 0
    assert sum(corner <= used for used in users.values()) == 3


def test_unrolled_strips_keep_every_quad_congruent():
    profile, edges = hollow_beam_profile(4, 0.3, 0.18)
    net = build_network_tube(X_TREFOIL, profile, edges)
    strips = net.strips()
    for strip, flat in zip(strips, unroll_network(net), strict=True):
        for a, b in ((0, 1), (0, 0), (1, 1)):  # rulings and both gluing edges
            d3 = np.linalg.norm(strip[1:, b] - strip[:-1, a] if a != b else strip[1:, a] - strip[:-1, a], axis=1)
            d2 = np.linalg.norm(flat[1:, b] - flat[:-1, a] if a != b else flat[1:, a] - flat[:-1, a], axis=1)
            np.testing.assert_allclose(d2, d3, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(flat[:, 1] - flat[:, 0], axis=1),
                                   np.linalg.norm(strip[:, 1] - strip[:, 0], axis=1), atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.integers(0, 5)), min_size=1, max_size=12),
       st.integers(2, 6))
def test_faces_follow_the_edge_list(edge_list, M):
    edges = sorted({tuple(sorted(e)) for e in edge_list if e[0] != e[1]})
    if not edges:
        return
    N = 6
    faces, strip = network_faces(M, N, edges)
    assert faces.shape == (len(edges) * (M - 1), 4)
    for k, (u, v) in enumerate(edges):
        block = faces[strip == k]
        assert (block[:, 0] % N == u).all() and (block[:, 1] % N == v).all()
        assert (block[:, 0] // N == np.arange(M - 1)).all()
    assert vertex_degrees(edges, N).sum() == 2 * len(edges)
    V = np.random.default_rng(0).normal(size=(M, N, 3))
    S = network_strips(V, edges)
    np.testing.assert_array_equal(S[:, :, 0], V[:, [u for u, _ in edges]].transpose(1, 0, 2))


def test_edge_validation_names_the_problem():
    with pytest.raises(InvalidInputError, match="outside"):
        validate_edges([[0, 7]], 4)
    with pytest.raises(InvalidInputError, match="itself"):
        validate_edges([[1, 1]], 4)
    with pytest.raises(InvalidInputError, match="more than once"):
        validate_edges([[0, 1], [1, 0]], 4)
    with pytest.raises(InvalidInputError, match=r"shape \(E, 2\)"):
        validate_edges([0, 1, 2], 4)
    with pytest.raises(InvalidInputError, match="outer > inner"):
        hollow_beam_profile(4, 0.2, 0.3)
