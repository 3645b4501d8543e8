"""Small pure-JAX geometric helpers used by the objective terms."""

from __future__ import annotations

import jax.numpy as jnp

from ctubes.tolerances import TINY

__all__ = ["point_triangle_squared_distance", "quad_centroids", "quad_corners", "quad_normals", "unit"]


def unit(v, axis=-1):
    return v / jnp.linalg.norm(v, axis=axis, keepdims=True)


def quad_corners(V, strip: int, j, closed_generatrix: bool = True):
    """Corners ``(G[j, s], G[j, s+1], G[j+1, s+1], G[j+1, s])`` of quads ``j`` (int array) of strip ``s``."""
    N = V.shape[1]
    s1 = (strip + 1) % N if closed_generatrix else strip + 1
    return V[j, strip], V[j, s1], V[j + 1, s1], V[j + 1, strip]


def quad_normals(V, strip: int, j, closed_generatrix: bool = True):
    """Unit normals (cross product of the diagonals) of quads ``j`` of strip ``strip``."""
    a, b, c, d = quad_corners(V, strip, j, closed_generatrix)
    return unit(jnp.cross(c - a, d - b))


def quad_centroids(V, strip: int, j, closed_generatrix: bool = True):
    a, b, c, d = quad_corners(V, strip, j, closed_generatrix)
    return 0.25 * (a + b + c + d)


def point_triangle_squared_distance(p, a, b, c):
    """Squared distance from points ``p (n, 3)`` to triangles ``(a, b, c)`` (each ``(n, 3)``), differentiable a.e.

    Inside the triangle's prism the distance is to its plane; outside, to the nearest of
    its three edges (segments), which then contains the closest point.
    """
    n = jnp.cross(b - a, c - a)
    nn = jnp.sum(n * n, axis=-1)
    # barycentric signs of the projection
    w = p - a
    s_ab = jnp.sum(jnp.cross(b - a, p - a) * n, axis=-1)
    s_bc = jnp.sum(jnp.cross(c - b, p - b) * n, axis=-1)
    s_ca = jnp.sum(jnp.cross(a - c, p - c) * n, axis=-1)
    inside = (s_ab >= 0) & (s_bc >= 0) & (s_ca >= 0)
    plane = jnp.sum(w * n, axis=-1) ** 2 / jnp.where(nn > 0, nn, 1.0)

    def seg(p, u, v):
        e = v - u
        t = jnp.clip(jnp.sum((p - u) * e, axis=-1) / jnp.maximum(jnp.sum(e * e, axis=-1), TINY), 0.0, 1.0)
        q = u + t[..., None] * e
        return jnp.sum((p - q) ** 2, axis=-1)

    edges = jnp.minimum(jnp.minimum(seg(p, a, b), seg(p, b, c)), seg(p, c, a))
    return jnp.where(inside, plane, edges)
