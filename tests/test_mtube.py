"""M-tubes, rotation-minimizing transport and the defect angle (sections 2.3.2, 3.4, 4.3.1)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ctubes
from _random_tubes import smooth_directrix
from ctubes.core.curves import curve_function


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), sides=st.integers(3, 6))
def test_mtube_edges_parallel_and_cross_sections_reflect(seed, sides):
    rng = np.random.default_rng(seed)
    X = smooth_directrix(rng, 12)
    tube = ctubes.build_tube(X, ctubes.regular_polygon(sides, 0.2), theta=rng.uniform(0, 6))
    V = tube.vertices
    edge = V[1:] - V[:-1]
    e = (X[1:] - X[:-1])[:, None, :]
    sine = np.linalg.norm(np.cross(edge, e), axis=-1) / (np.linalg.norm(edge, axis=-1) * np.linalg.norm(e, axis=-1))
    assert sine.max() < 1e-12

    # Orthogonal cross-sections of consecutive edges are mirror images across the bisecting plane.
    T = (X[1:] - X[:-1]) / np.linalg.norm(X[1:] - X[:-1], axis=1, keepdims=True)
    B = ctubes.bisector_normals(X)
    for j in range(1, len(X) - 1):
        w = V[j] - X[j]
        before = w - np.outer(w @ T[j - 1], T[j - 1])
        after = w - np.outer(w @ T[j], T[j])
        np.testing.assert_allclose(ctubes.core.mtube.reflect(before, B[j]), after, atol=1e-13)


def test_closed_mtube_seam_uses_wraparound_bisector():
    X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 199, closed=True)
    B = ctubes.bisector_normals(X)
    np.testing.assert_array_equal(X[0], X[-1])
    np.testing.assert_allclose(B[0], B[-1])
    t_last, t_first = X[-1] - X[-2], X[1] - X[0]
    expected = t_last / np.linalg.norm(t_last) + t_first / np.linalg.norm(t_first)
    np.testing.assert_allclose(B[0], expected / np.linalg.norm(expected), atol=1e-15)


def test_transport_keeps_vectors_orthogonal_and_unit():
    X = smooth_directrix(np.random.default_rng(1), 40)
    U = ctubes.transport(X, [1.0, 0.0, 0.0])
    T = np.diff(X, axis=0)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    assert np.abs(np.sum(U * T, axis=1)).max() < 1e-13
    np.testing.assert_allclose(np.linalg.norm(U, axis=1), np.linalg.norm(U[0]), rtol=1e-13)


def _total_torsion(name, **params):
    f, _ = curve_function(name, **params)
    d1 = jax.vmap(jax.jacfwd(f))
    d2 = jax.vmap(jax.jacfwd(jax.jacfwd(f)))
    d3 = jax.vmap(jax.jacfwd(jax.jacfwd(jax.jacfwd(f))))
    t = jnp.linspace(0.0, 1.0, 40001)
    a, b, c = d1(t), d2(t), d3(t)
    cross = jnp.cross(a, b)
    tau = jnp.sum(cross * c, -1) / jnp.sum(cross * cross, -1)
    return float(jnp.trapezoid(tau * jnp.linalg.norm(a, axis=-1), t))


def _closed_samples(name, M, **params):
    f, _ = curve_function(name, **params)
    X = np.array(f(jnp.linspace(0.0, 1.0, M)))
    X[-1] = X[0]
    return X


def _angle_error(a, b):
    return abs((a - b + np.pi) % (2 * np.pi) - np.pi)


@pytest.mark.parametrize("name,params", [("trefoil", {}), ("torus_knot", {"p": 2, "q": 3, "minor_radius": 0.4}),
                                         ("figure_eight", {})])
def test_defect_angle_converges_to_total_torsion(name, params):
    smooth = (-_total_torsion(name, **params)) % (2 * np.pi)  # sign convention: see ctubes.defect_angle
    errors = [_angle_error(ctubes.defect_angle(_closed_samples(name, M, **params)), smooth) for M in (100, 400, 1600)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-3
    assert errors[1] / errors[2] > 3.0  # second order: about 16


def test_trefoil_defect_angle_golden():
    X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 199, closed=True)
    assert np.degrees(ctubes.defect_angle(X)) == pytest.approx(232.5898, abs=1e-3)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), shift=st.integers(1, 120))
def test_defect_angle_invariant_under_rigid_motion_and_start_point(seed, shift):
    rng = np.random.default_rng(seed)
    X = _closed_samples("trefoil", 241)
    phi = ctubes.defect_angle(X)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))  # proper rotation
    moved = X @ q.T + rng.normal(size=3) * 5
    assert _angle_error(ctubes.defect_angle(moved), phi) < 1e-9
    rolled = np.roll(X[:-1], -shift, axis=0)
    rolled = np.vstack([rolled, rolled[:1]])
    assert _angle_error(ctubes.defect_angle(rolled), phi) < 1e-9


def test_defect_angle_predicts_mtube_closure_shift():
    """A triangle ends rotated by phi: vertex i of the last section sits where vertex i+k started, k = 2 (240 deg)."""
    X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 199, closed=True)
    tube = ctubes.build_tube(X, ctubes.regular_polygon(3, 0.3))
    report = tube.metrics()
    assert report["best_shift"] == round(report["defect_angle_deg"] / 120) % 3 == 2
    # The residual rotation 240 - 232.59 deg moves each vertex by 2 r sin(7.41/2 deg) on a profile of diagonal D.
    G0 = tube.vertices[0] - X[0]
    r = np.linalg.norm(G0, axis=1).mean()
    D = np.ptp(tube.vertices[0], axis=0).max()
    assert 0.5 < report["closure_error"] / (2 * r * np.sin(np.radians(240 - report["defect_angle_deg"]) / 2) / D) < 2


def test_closure_measures_use_numpy_for_numpy_and_trace_for_jax():
    """A tube's metrics run no JAX; eqs. (6) and (7) still trace and differentiate for JAX arrays."""
    from ctubes.core.metrics import closure_chamfer, closure_exact, closure_report, signed_gluing_edge_lengths

    X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 12), 61, closed=True)
    tube = ctubes.build_tube(X, ctubes.regular_polygon(4, 0.3))
    V = tube.vertices
    for f in (closure_chamfer, closure_exact):
        numpy_value, jax_value = f(V), f(jnp.asarray(V))
        assert not isinstance(numpy_value, jax.Array) and isinstance(jax_value, jax.Array)
        assert float(jax_value) == pytest.approx(float(numpy_value), rel=1e-12)
    lengths = signed_gluing_edge_lengths(V, X)
    assert type(lengths) is np.ndarray and lengths.shape == (60, 4)
    report = closure_report(V)
    assert report["exact_best"] == pytest.approx(float(closure_exact(V, report["best_shift"])), rel=1e-15)
    # gradient of eq. (7) in the last cross-section: (G_last - G_first) / (N D^2) with D fixed
    D = float(jnp.linalg.norm(jnp.max(V[0], axis=0) - jnp.min(V[0], axis=0)))
    g = jax.grad(lambda W: closure_exact(W, 0, D))(jnp.asarray(V))
    np.testing.assert_allclose(np.asarray(g[-1]), (V[-1] - V[0]) / (4 * D**2), rtol=1e-12)
