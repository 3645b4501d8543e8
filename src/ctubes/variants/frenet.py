"""The Frenet-frame form of the smooth C-tube (Appendix B.2): the frame, plane normals from the angles phi and psi,
and the ruling-angle rate of eq. (18).

:func:`ctubes.variants.smooth.solve_smooth_ctube` integrates the frame-free form; these functions express its
solutions in the paper's Frenet-frame angles, where the curvature does not vanish.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ctubes import _jax  # noqa: F401  (float64)
from ctubes.errors import DegenerateConstructionError

__all__ = ["frenet_frame", "frenet_plane_normals", "ruling_angle_rate"]


@functools.lru_cache(maxsize=16)
def _jitted_frenet_derivatives(directrix):
    """First three derivatives of the curve at ``t (T,)``, jitted once per curve."""
    def derivatives(s):
        d1 = jax.jacfwd(directrix)
        d2 = jax.jacfwd(d1)
        return d1(s), d2(s), jax.jacfwd(d2)(s)

    return jax.jit(jax.vmap(derivatives))


def frenet_frame(directrix, t) -> tuple[np.ndarray, ...]:
    """Frenet frame, curvature and torsion of a jax-traceable curve, per unit arc length.

    Parameters
    ----------
    directrix : callable
        ``X(t) -> (3,)`` written with ``jax.numpy``.
    t : (T,) float array

    Returns
    -------
    T, N, B : (T, 3) float arrays
    kappa, tau : (T,) float arrays

    Raises
    ------
    DegenerateConstructionError
        Where the curvature vanishes (relative to the speed) the frame is undefined.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))

    d1, d2, d3 = (np.asarray(v) for v in _jitted_frenet_derivatives(directrix)(jnp.asarray(t)))
    c = np.cross(d1, d2)
    cn = np.linalg.norm(c, axis=1)
    v = np.linalg.norm(d1, axis=1)
    bad = np.flatnonzero(cn <= 1e-9 * v**3)
    if bad.size:
        raise DegenerateConstructionError(f"the Frenet frame is undefined where the curvature vanishes "
                                          f"(t = {t[bad[0]]:.6g}); use the frame-free solve_smooth_ctube")
    T = d1 / v[:, None]
    B = c / cn[:, None]
    N = np.cross(B, T)
    kappa = cn / v**3
    tau = np.einsum("tk,tk->t", c, d3) / cn**2
    return T, N, B, kappa, tau


def frenet_plane_normals(directrix, phi, psi):
    """Plane normals from the paper's angles (Appendix B.2) as a jax-traceable ``P(t) -> (N, 3)``.

    ``P_i = cos phi_i cos psi_i T + cos phi_i sin psi_i N + sin phi_i B`` in the Frenet
    frame of ``directrix``.

    Parameters
    ----------
    directrix : callable
        Jax-traceable ``X(t) -> (3,)`` with non-vanishing curvature (check with
        :func:`frenet_frame`; the normals are NaN where it vanishes).
    phi, psi : callable
        Jax-traceable ``t -> (N,)`` angle functions.

    Returns
    -------
    callable
    """
    def frame(t):
        d1 = jax.jacfwd(directrix)(t)
        d2 = jax.jacfwd(jax.jacfwd(directrix))(t)
        T = d1 / jnp.linalg.norm(d1)
        B = jnp.cross(d1, d2)
        B = B / jnp.linalg.norm(B)
        return T, jnp.cross(B, T), B

    def normals(t):
        T, Nv, B = frame(t)
        f, s = jnp.atleast_1d(phi(t)), jnp.atleast_1d(psi(t))
        return ((jnp.cos(f) * jnp.cos(s))[:, None] * T + (jnp.cos(f) * jnp.sin(s))[:, None] * Nv
                + jnp.sin(f)[:, None] * B)

    return normals


def ruling_angle_rate(xi, phi, psi, dphi, dpsi, kappa, tau):
    """Right-hand side of eq. (18): ``xi'`` per unit arc length, arrays broadcast together.

    ``xi`` is the ruling angle from ``V_i = (B x P_i) / |B x P_i|`` towards ``P_i x V_i``;
    ``dphi``, ``dpsi`` are derivatives per unit arc length.
    """
    sec_f, sec_s = 1 / np.cos(phi), 1 / np.cos(psi)
    c_tau = (-0.5 * (1 + np.cos(2 * psi) * np.cos(2 * xi)) * sec_f * sec_s
             - np.cos(phi) * np.cos(psi) * np.sin(xi) ** 2 + np.tan(phi) * np.sin(psi) * np.sin(2 * xi))
    c_k = -(np.sin(phi) * np.sin(xi) + np.tan(psi) * np.cos(xi)) * np.sin(xi)
    c_phi = (np.tan(phi) * np.cos(xi) - sec_f * np.tan(psi) * np.sin(xi)) * np.sin(xi)
    c_psi = -(np.sin(phi) * np.sin(xi) + np.tan(psi) * np.cos(xi)) * np.sin(xi)
    return c_tau * tau + c_k * kappa + c_phi * dphi + c_psi * dpsi
