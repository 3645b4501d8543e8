"""Smooth C-tubes (Appendix B): the three checks of issue 6, the paper's eq. (18), degenerate input."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ctubes
from ctubes.core.curves import curve_function
from ctubes.errors import DegenerateConstructionError
from ctubes.variants.smooth import (
    developability_residual,
    discrete_inputs,
    frenet_frame,
    frenet_plane_normals,
    ruling_angle_rate,
    solve_smooth_ctube,
    spline_curve,
)

GOLDEN = Path(__file__).parent / "golden" / "smooth_convergence.json"
HELIX, _ = curve_function("helix", radius=1.0, pitch=0.8, turns=1.0)
NG = 4


def tilted_planes(t):
    """Smooth non-normal construction planes, one per gluing curve."""
    d = jax.jacfwd(HELIX)(t)
    T = d / jnp.linalg.norm(d)
    tilt = 0.25 * jnp.stack([jnp.sin(2 * t + jnp.arange(NG)), jnp.cos(3 * t - jnp.arange(NG)), 0.3 * jnp.ones(NG)], -1)
    return T[None, :] + tilt


def apex_function(t):
    return 1.0 + 0.4 * jnp.sin(2 * jnp.pi * t)


def generatrix_in_planes(X0, P0, radius=0.25, phase=0.3):
    P0 = np.broadcast_to(P0, (NG, 3))
    out = []
    for i, p in enumerate(P0):
        p = p / np.linalg.norm(p)
        u = np.cross(p, [0.0, 0.0, 1.0])
        u /= np.linalg.norm(u)
        w = np.cross(p, u)
        angle = 2 * np.pi * i / NG + phase
        out.append(X0 + radius * (np.cos(angle) * u + np.sin(angle) * w))
    return np.array(out)


def general_generatrix():
    return generatrix_in_planes(np.asarray(HELIX(0.0)), np.asarray(tilted_planes(0.0)))


def test_developability_residual_at_solver_tolerance():
    """(a) det(T, R, R') of eq. (17), R' from differences of the dense output, not from the solver's rhs."""
    t = np.linspace(0.05, 0.95, 19)
    residuals = {}
    for rtol in (1e-5, 1e-11):
        sol = solve_smooth_ctube(HELIX, general_generatrix(), np.linspace(0, 1, 3), tilted_planes, apex_function,
                                 rtol=rtol, atol=rtol * 1e-2)
        residuals[rtol] = np.abs(developability_residual(sol, HELIX, t)).max()
    assert residuals[1e-11] < 1e-8
    assert residuals[1e-5] > 10 * residuals[1e-11]  # the residual is the solver's error, not the model's


def test_normal_planes_and_unit_apex_follow_the_rotation_minimizing_frame():
    """(b) xi' = -tau: the ruling angle in the Frenet frame falls at the rate of the torsion."""
    t = np.linspace(0, 1, 41)
    T, N, B, _, tau = frenet_frame(HELIX, t)
    angles = 2 * np.pi * np.arange(NG) / NG
    G0 = np.asarray(HELIX(0.0)) + 0.3 * (np.cos(angles)[:, None] * N[0] + np.sin(angles)[:, None] * B[0])
    sol = solve_smooth_ctube(HELIX, G0, t, rtol=1e-11, atol=1e-13)
    xi = np.arctan2(np.einsum("tik,tk->ti", sol.rulings, B), np.einsum("tik,tk->ti", sol.rulings, N))
    speed = np.linalg.norm(np.asarray(jax.vmap(jax.jacfwd(HELIX))(jnp.asarray(t))), axis=1)
    assert np.ptp(speed) < 1e-12 and np.ptp(tau) < 1e-12  # constant speed and torsion: exact comparison
    arc = speed[0] * t
    drift = np.unwrap(xi, axis=0) - (xi[0][None, :] - tau[0] * arc[:, None])
    assert np.abs(drift).max() < 1e-9
    assert np.abs(sol.lengths - 0.3).max() < 1e-10  # a = 1, normal planes: parallel curves (Monge tube)
    assert abs(tau[0]) > 0.1  # the check is not vacuous


def test_frame_free_solution_obeys_the_papers_eq_18():
    """The frame-free rulings, expressed as the angle xi of Appendix B.2, satisfy eq. (18)."""
    phi = lambda t: 0.3 * jnp.sin(3 * t + jnp.arange(NG))  # noqa: E731
    psi = lambda t: 0.25 * jnp.cos(2 * t + 0.5 * jnp.arange(NG))  # noqa: E731
    planes = frenet_plane_normals(HELIX, phi, psi)
    G0 = generatrix_in_planes(np.asarray(HELIX(0.0)), np.asarray(planes(0.0)), 0.3, 0.4)
    sol = solve_smooth_ctube(HELIX, G0, np.linspace(0, 1, 3), planes, rtol=1e-12, atol=1e-14)

    def xi_at(s):
        _, _, B, kappa, tau = frenet_frame(HELIX, [s])
        P = np.asarray(planes(s))
        V = np.cross(B[0][None], P)
        V /= np.linalg.norm(V, axis=-1, keepdims=True)
        R = sol.state([s])[0][0]
        return np.arctan2(np.sum(R * np.cross(P, V), -1), np.sum(R * V, -1)), kappa[0], tau[0]

    h = 1e-4
    for s in np.linspace(0.1, 0.9, 5):
        xi, kappa, tau = xi_at(s)
        rate = (xi_at(s + h)[0] - xi_at(s - h)[0]) / (2 * h)
        v = float(jnp.linalg.norm(jax.jacfwd(HELIX)(s)))
        dphi, dpsi = np.asarray(jax.jacfwd(phi)(s)) / v, np.asarray(jax.jacfwd(psi)(s)) / v
        expected = v * ruling_angle_rate(xi, np.asarray(phi(s)), np.asarray(psi(s)), dphi, dpsi, kappa, tau)
        assert np.abs(rate - expected).max() < 1e-6
        assert np.abs(expected).max() > 0.05


def test_discrete_construction_converges_to_the_smooth_curves():
    """(c) Algorithm 1 with matching inputs approaches the smooth gluing curves; reports the observed order."""
    golden = json.loads(GOLDEN.read_text())
    G0 = general_generatrix()
    errors = []
    for M in golden["M"]:
        t = np.linspace(0, 1, M)
        smooth = solve_smooth_ctube(HELIX, G0, t, tilted_planes, apex_function, rtol=1e-12, atol=1e-14).vertices
        X, P, a = discrete_inputs(HELIX, t, tilted_planes, apex_function)
        errors.append(float(np.abs(ctubes.construct(X, G0, P, a) - smooth).max()))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    print(f"\nsmooth vs discrete C-tube, max vertex error by M: {dict(zip(golden['M'], errors, strict=True))}")
    print(f"observed order of convergence: {np.round(orders, 4).tolist()}")
    assert np.all(orders > 1.95) and np.all(orders < 2.05)
    np.testing.assert_allclose(errors, golden["max_error"], rtol=1e-3)


def test_unit_speed_line_with_constant_apex_gives_exponential_lengths():
    """Straight directrix, normal planes, a constant: G' points at X + T / (1 - a), so l = l0 exp(-(1 - a) t)."""
    line = lambda t: jnp.stack([0.0 * t, 0.0 * t, t])  # noqa: E731
    t = np.linspace(0, 2, 9)
    sol = solve_smooth_ctube(line, [[0.5, 0, 0], [0, 0.5, 0]], t, apex=0.6, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sol.lengths, 0.5 * np.exp(-0.4 * t)[:, None] * np.ones(2), rtol=1e-10)


def test_inflection_is_fine_frame_free_but_refused_by_the_frenet_frame():
    """A planar S-curve has zero curvature at t = 0.5: rulings stay put (no torsion), Frenet refuses."""
    s_curve = lambda t: jnp.stack([t, 0.3 * jnp.sin(2 * jnp.pi * t), 0.0 * t])  # noqa: E731
    with pytest.raises(DegenerateConstructionError, match="curvature vanishes"):
        frenet_frame(s_curve, [0.5])
    G0 = [[0.0, 0.0, 0.2], [0.0, 0.0, -0.2]]
    t = np.linspace(0, 1, 21)
    sol = solve_smooth_ctube(s_curve, G0, t, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(sol.rulings[:, :, 2], np.array([[1.0, -1.0]]).repeat(21, 0), atol=1e-10)


def test_spline_directrix_matches_the_sampled_spline():
    Q = ctubes.sample_curve("trefoil", 12)
    X, dX, d2X = spline_curve(Q, closed=True)
    samples = ctubes.sample_spline(Q, 25, closed=True)
    np.testing.assert_allclose(np.stack([X(s) for s in np.linspace(0, 1, 25)]), samples, atol=1e-12)
    T0 = dX(0.0) / np.linalg.norm(dX(0.0))
    profile = ctubes.regular_polygon(3, 0.3)
    u = np.cross(T0, [0, 0, 1.0])
    u /= np.linalg.norm(u)
    G0 = X(0.0) + profile[:, :1] * u + profile[:, 1:] * np.cross(T0, u)
    sol = solve_smooth_ctube((X, dX, d2X), G0, np.linspace(0, 1, 50), rtol=1e-9, atol=1e-11)
    assert np.abs(sol.lengths - 0.3).max() < 1e-7


def test_degenerate_planes_are_refused_with_the_parameter():
    line = lambda t: jnp.stack([t, 0.0 * t, 0.0 * t])  # noqa: E731
    # Plane normals turning from the tangent x to y: at t = 1 the plane contains the tangent.
    planes = lambda t: jnp.stack([jnp.cos(t * jnp.pi / 2), jnp.sin(t * jnp.pi / 2), 0.0 * t])  # noqa: E731
    with pytest.raises(DegenerateConstructionError, match="contains the directrix tangent"):
        solve_smooth_ctube(line, [[0.0, 0.0, 0.3]], np.linspace(0, 1, 5), planes)
    with pytest.raises(DegenerateConstructionError, match="off its first construction plane"):
        solve_smooth_ctube(line, [[0.1, 0.0, 0.3]], np.linspace(0, 1, 5))
    with pytest.raises(DegenerateConstructionError, match="on the directrix"):
        solve_smooth_ctube(line, [[0.0, 0.0, 0.0]], np.linspace(0, 1, 5))


def test_discrete_tube_is_exactly_developable_and_close_to_the_smooth_one():
    from ctubes.variants.smooth import discrete_tube

    G0 = general_generatrix()
    coarse = discrete_tube(HELIX, G0, 60, tilted_planes, apex_function, rtol=1e-11, atol=1e-13)
    fine = discrete_tube(HELIX, G0, 120, tilted_planes, apex_function, rtol=1e-11, atol=1e-13)
    for tube in (coarse, fine):
        assert tube.metrics()["max_quad_nonplanarity"] < 1e-10
    ratio = coarse.meta["smooth_deviation"] / fine.meta["smooth_deviation"]
    assert 3.5 < ratio < 4.5  # second order
