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
