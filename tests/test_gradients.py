"""JAX gradients of the construction equal central finite differences, for every input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ctubes
from _random_tubes import admissible_normals, random_apex
from ctubes.core.generatrix import place_generatrix_jax
from ctubes.core.spline import sampling_matrix

K, M, SIDES = 7, 25, 4


def _setup():
    rng = np.random.default_rng(11)
    angles = 2 * np.pi * np.arange(K) / K
    Q = np.c_[2 * np.cos(angles), 2 * np.sin(angles), 0.4 * np.sin(2 * angles)] + 0.1 * rng.normal(size=(K, 3))
    S = sampling_matrix(K, M, closed=True)
    X = S @ Q
    P = admissible_normals(rng, X, SIDES, 30.0)
    a = random_apex(rng, M, 0.95, 1.05)
    weights = rng.normal(size=(M, SIDES, 3))
    return Q, S, P, a, weights


Q0, S, P0, A0, W = _setup()
PROFILE = ctubes.regular_polygon(SIDES, 0.3)


def scalar(Q, P, a, theta, scale):
    X = jnp.asarray(S) @ Q
    G0 = place_generatrix_jax(X, PROFILE, theta, scale, P[0])
    V = ctubes.construct_jax(X, G0, P, a)
    return jnp.sum(jnp.sin(V) * W) + 0.1 * jnp.sum(V**2)


ARGS = (jnp.asarray(Q0), jnp.asarray(P0), jnp.asarray(A0), 0.3, 1.1)


@pytest.mark.parametrize("argnum,name", [(0, "control_points"), (1, "plane_normals"), (2, "apex"), (3, "theta"),
                                         (4, "scale")])
def test_gradient_matches_central_differences(argnum, name):
    grad = jax.jit(jax.grad(scalar, argnums=argnum))(*ARGS)
    rng = np.random.default_rng(argnum)
    f = jax.jit(scalar)
    base = ARGS[argnum]
    for _ in range(3):
        direction = rng.normal(size=np.shape(base))
        direction /= np.linalg.norm(direction)
        h = 1e-5
        plus = list(ARGS)
        minus = list(ARGS)
        plus[argnum] = base + h * direction
        minus[argnum] = base - h * direction
        fd = (float(f(*plus)) - float(f(*minus))) / (2 * h)
        analytic = float(np.sum(np.asarray(grad) * direction))
        assert analytic == pytest.approx(fd, rel=1e-6, abs=1e-8), name


def _sweep_inputs(shared: bool):
    X = S @ Q0
    P = P0[:, 0] if shared else P0
    G0 = ctubes.place_generatrix(X, PROFILE, 0.3, 1.1, plane_normals=P)  # numpy: no eager JAX compilations
    return X, G0, P, A0


@pytest.mark.parametrize("shared", [True, False], ids=["one normal per vertex", "one normal per gluing vertex"])
def test_hand_written_adjoint_equals_autodiff(shared):
    """The sweep's custom VJP (eqs. (1)-(3) differentiated by hand) is jax.grad's gradient to rounding."""
    args = _sweep_inputs(shared)

    def loss(custom):
        return lambda *z: jnp.sum(jnp.sin(ctubes.construct_jax(*z, custom_adjoint=custom)) * W)

    both = jax.jit(lambda *z: [jax.value_and_grad(loss(c), argnums=(0, 1, 2, 3))(*z) for c in (True, False)])
    (v_ours, ours), (v_ref, reference) = both(*args)
    assert float(v_ours) == float(v_ref)
    for name, g, r in zip(("directrix", "generatrix", "plane_normals", "apex"), ours, reference, strict=True):
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(r))), err_msg=name)
    assert not np.any(np.asarray(ours[2][0])) and float(ours[3][0]) == 0.0  # P[0], apex[0] are not swept


def test_hand_written_adjoint_under_vmap_and_forward_mode_without_it():
    X, G0, P, a = _sweep_inputs(True)
    Xs, G0s = np.stack([X, 1.1 * X]), np.stack([G0, 1.1 * G0])

    def loss(custom):
        sweep = jax.vmap(lambda x, g: ctubes.construct_jax(x, g, P, a, custom_adjoint=custom))
        return lambda Xs: jnp.sum(sweep(Xs, G0s) ** 2)

    def both(Xs, a, tangent):
        _, jvp = jax.jvp(lambda a: jnp.sum(ctubes.construct_jax(X, G0, P, a, custom_adjoint=False) ** 2), (a,),
                         (tangent,))
        vjp = jax.grad(lambda a: jnp.sum(ctubes.construct_jax(X, G0, P, a) ** 2))(a)
        return jax.grad(loss(True))(Xs), jax.grad(loss(False))(Xs), jvp, jnp.sum(vjp * tangent)

    ours, reference, jvp, vjp = jax.jit(both)(Xs, a, np.ones_like(a))
    np.testing.assert_allclose(ours, reference, rtol=1e-12, atol=1e-10)
    # forward mode needs plain autodiff; it agrees with the custom reverse mode
    assert float(jvp) == pytest.approx(float(vjp), rel=1e-12)
