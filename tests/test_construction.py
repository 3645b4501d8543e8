"""Property tests of Algorithm 1: planarity, incidence and cone apices, for any admissible input."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ctubes
from _random_tubes import admissible_normals, random_apex, smooth_directrix
from ctubes.errors import DegenerateConstructionError

seeds = st.integers(0, 2**32 - 1)
common = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _random_case(seed, nonplanar, sides):
    rng = np.random.default_rng(seed)
    M = int(rng.choice([4, 12]))
    X = smooth_directrix(rng, M)
    P = admissible_normals(rng, X, sides if nonplanar else None)
    a = random_apex(rng, M)
    profile = ctubes.regular_polygon(sides, rng.uniform(0.1, 0.4)) + 0.03 * rng.normal(size=(sides, 2))
    G0 = ctubes.place_generatrix(X, profile, theta=rng.uniform(0, 6.3), plane_normals=P)
    return X, G0, P, a


@common
@given(seed=seeds, nonplanar=st.booleans(), sides=st.integers(3, 7))
def test_quads_planar_vertices_in_planes_edges_through_apices(seed, nonplanar, sides):
    X, G0, P, a = _random_case(seed, nonplanar, sides)
    try:
        V = ctubes.construct(X, G0, P, a)
    except DegenerateConstructionError:
        return  # refused loudly is fine; silent garbage is not (checked in test_errors)
    assert ctubes.max_quad_nonplanarity(V, closed_generatrix=True) <= 1e-10

    Pu = P / np.linalg.norm(P, axis=-1, keepdims=True)
    Pu = np.broadcast_to(Pu[:, None, :] if Pu.ndim == 2 else Pu, V.shape)
    size = np.abs(V - X[:, None, :]).max()
    assert np.abs(np.einsum("jik,jik->ji", V - X[:, None, :], Pu)).max() <= 1e-11 * size

    # Section 3.3.1: the scale center of step j lies on the line of directrix edge j-1,
    # and every gluing-curve edge of that step points at it.
    C = (X[1:] - a[1:, None] * X[:-1]) / (1 - a[1:, None])
    e = X[1:] - X[:-1]
    assert np.linalg.norm(np.cross(C - X[:-1], e), axis=1).max() <= 1e-9 * np.linalg.norm(C - X[:-1], axis=1).max()
    edge = V[1:] - V[:-1]
    to_apex = C[:, None, :] - V[:-1]
    sine = np.linalg.norm(np.cross(edge, to_apex), axis=-1) / (
        np.linalg.norm(edge, axis=-1) * np.linalg.norm(to_apex, axis=-1))
    assert sine.max() <= 1e-9


@common
@given(seed=seeds, sides=st.integers(3, 6))
def test_apex_one_gives_edges_parallel_to_directrix(seed, sides):
    rng = np.random.default_rng(seed)
    M = int(rng.choice([4, 12]))
    X = smooth_directrix(rng, M)
    P = admissible_normals(rng, X, sides)
    G0 = ctubes.place_generatrix(X, ctubes.regular_polygon(sides, 0.2), plane_normals=P)
    V = ctubes.construct(X, G0, P, np.ones(M))
    edge = V[1:] - V[:-1]
    e = (X[1:] - X[:-1])[:, None, :]
    sine = np.linalg.norm(np.cross(edge, e), axis=-1) / (np.linalg.norm(edge, axis=-1) * np.linalg.norm(e, axis=-1))
    assert sine.max() <= 1e-10


def test_open_generatrix_gives_n_minus_one_strips():
    X = smooth_directrix(np.random.default_rng(3), 20)
    tube = ctubes.build_tube(X, [[-0.2, 0.0], [0.0, 0.1], [0.2, 0.0]], closed_generatrix=False)
    assert tube.num_strips == 2
    assert ctubes.strips(tube.vertices, closed_generatrix=False).shape == (2, 20, 2, 3)
    assert ctubes.max_quad_nonplanarity(tube.vertices, closed_generatrix=False) <= 1e-10


def test_numpy_and_jax_paths_agree():
    rng = np.random.default_rng(7)
    X = smooth_directrix(rng, 30)
    P = admissible_normals(rng, X, 4)
    a = random_apex(rng, 30, 0.95, 1.05)
    G0 = ctubes.place_generatrix(X, ctubes.regular_polygon(4, 0.2), plane_normals=P)
    V1 = ctubes.construct(X, G0, P, a)
    V2 = np.asarray(ctubes.construct_jax(X, G0, P, a))
    np.testing.assert_allclose(V1, V2, rtol=0, atol=1e-12)


def test_generatrix_lands_on_first_plane_after_projection():
    X = np.array([[0.0, 0, 0], [0, 0, 1], [0, 0.2, 2]])
    P = np.array([[0.3, 0.0, 1.0], [0.0, 0.1, 1.0], [0.0, 0.2, 1.0]])
    G0 = ctubes.place_generatrix(X, ctubes.regular_polygon(5, 0.5), theta=0.4, plane_normals=P)
    assert np.abs((G0 - X[0]) @ (P[0] / np.linalg.norm(P[0]))).max() < 1e-14
    # Projection is along the first edge: the (u, v) footprint is unchanged.
    np.testing.assert_allclose(np.sort(np.linalg.norm(G0[:, :2], axis=1)), np.full(5, 0.5), atol=1e-14)
