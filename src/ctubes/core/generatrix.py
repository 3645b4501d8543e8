"""Generatrices: profiles and their placement at the start of the directrix.

A profile is drawn in 2D, ``(N, 2)`` coordinates ``(u, v)`` in the plane
orthogonal to the first directrix edge, or ``(N, 3)`` with a third coordinate
along that edge. :func:`place_generatrix` puts it at the first directrix vertex,
rotates it by ``theta`` about the first edge, scales it, and projects each
vertex along the first edge onto its first construction plane, so designers
never think about the shear an oblique plane introduces.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ctubes import _jax  # noqa: F401
from ctubes._validate import as_float_array
from ctubes.errors import InvalidInputError

__all__ = ["place_generatrix", "place_generatrix_jax", "regular_polygon", "signed_area", "start_frame_jax"]


def regular_polygon(sides: int, circumradius: float = 1.0, phase: float = 0.0) -> np.ndarray:
    """Counter-clockwise regular polygon.

    Parameters
    ----------
    sides : int
        n >= 3.
    circumradius : float
    phase : float
        Angle of the first vertex, radians.

    Returns
    -------
    (n, 2) float array

    Examples
    --------
    >>> np.round(regular_polygon(4), 6).tolist()
    [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [-0.0, -1.0]]
    """
    if int(sides) != sides or sides < 3:
        raise InvalidInputError(f"sides: expected an integer >= 3, received {sides!r}")
    if not (np.isfinite(circumradius) and circumradius > 0):
        raise InvalidInputError(f"circumradius: expected a positive number, received {circumradius!r}")
    angles = phase + 2 * np.pi * np.arange(int(sides)) / int(sides)
    return circumradius * np.c_[np.cos(angles), np.sin(angles)]


def signed_area(profile) -> float:
    """Signed area of a closed 2D profile: positive when counter-clockwise."""
    p = np.asarray(profile, dtype=float)[:, :2]
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def start_frame_jax(directrix, up=None, xp=jnp):
    """Right-handed frame ``(u, v, T)`` at the first directrix vertex, ``T`` along the first edge.

    ``v`` is ``up`` made orthogonal to ``T``; by default ``up`` is the z axis, or the
    y axis when the first edge is within about 25 degrees of z. ``xp`` is ``jax.numpy``
    (default) or ``numpy``.

    Returns
    -------
    (3, 3) array with rows ``u, v, T``
    """
    T = directrix[1] - directrix[0]
    T = T / xp.linalg.norm(T)
    if up is None:
        z, y = xp.array([0.0, 0.0, 1.0]), xp.array([0.0, 1.0, 0.0])
        up = xp.where(xp.abs(T @ z) < 0.9, z, y)
    up = xp.asarray(up, dtype=float)
    v = up - (up @ T) * T
    v = v / xp.linalg.norm(v)
    u = xp.cross(v, T)
    return xp.stack([u, v, T])


def place_generatrix_jax(directrix, profile, theta=0.0, scale=1.0, first_normals=None, up=None, xp=jnp):
    """Unchecked :func:`place_generatrix`, pure JAX by default (``xp=numpy`` for interactive use).

    ``first_normals`` is ``(3,)`` or ``(N, 3)``.
    """
    frame = start_frame_jax(directrix, up, xp)
    u, v, T = frame[0], frame[1], frame[2]
    profile = xp.asarray(profile, dtype=float)
    x, y = profile[:, 0], profile[:, 1]
    w = profile[:, 2] if profile.shape[1] == 3 else xp.zeros_like(x)
    c, s = xp.cos(theta), xp.sin(theta)
    pu, pv = c * x - s * y, s * x + c * y
    X0 = directrix[0]
    points = X0 + scale * (pu[:, None] * u + pv[:, None] * v + w[:, None] * T)
    if first_normals is None:
        return points
    n = xp.broadcast_to(xp.asarray(first_normals, dtype=float), points.shape)
    shift = xp.sum((points - X0) * n, axis=-1) / (n @ T)
    return points - shift[:, None] * T


def place_generatrix(directrix, profile, theta: float = 0.0, scale: float = 1.0, plane_normals=None,
                     up=None) -> np.ndarray:
    """Place a profile as the first cross-section of a tube.

    Parameters
    ----------
    directrix : (M, 3) float array
    profile : (N, 2) or (N, 3) float array
        ``(u, v)`` coordinates in the plane orthogonal to the first edge (``(u, v, T)``
        right-handed), optionally a third coordinate along the first edge.
    theta : float
        Rotation about the first edge, radians.
    scale : float
    plane_normals : (M, 3) or (M, N, 3) float array, optional
        When given, each vertex is projected along the first edge onto its first
        construction plane ``plane_normals[0]`` (``plane_normals[0, i]``).
    up : (3,) float array, optional
        Direction that the profile's ``v`` axis points to (see :func:`start_frame_jax`).

    Returns
    -------
    (N, 3) float array

    Examples
    --------
    >>> X = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    >>> G0 = place_generatrix(X, [[0.0, 1.0], [1.0, 0.0]], plane_normals=[[1, 1, 0], [1, 0, 0], [1, 0, 0]])
    >>> np.round(G0, 6).tolist()  # projected onto the plane x + y = 0
    [[0.0, 0.0, 1.0], [-1.0, 1.0, 0.0]]
    """
    X = as_float_array("directrix", directrix, ("M", 3), min_sizes={0: 2})
    prof = np.asarray(profile, dtype=float)
    if prof.ndim != 2 or prof.shape[1] not in (2, 3) or prof.shape[0] < 2:
        raise InvalidInputError(f"profile: expected shape (N, 2) or (N, 3) with N >= 2, received {prof.shape}")
    as_float_array("profile", prof, prof.shape)
    if not np.isfinite(theta):
        raise InvalidInputError(f"theta: expected a finite angle, received {theta!r}")
    if not (np.isfinite(scale) and scale != 0):
        raise InvalidInputError(f"scale: expected a finite non-zero factor, received {scale!r}")
    first = None
    if plane_normals is not None:
        P = np.asarray(plane_normals, dtype=float)
        if P.ndim not in (2, 3) or P.shape[0] != X.shape[0] or P.shape[-1] != 3 or (
                P.ndim == 3 and P.shape[1] != prof.shape[0]):
            raise InvalidInputError(f"plane_normals: expected shape ({X.shape[0]}, 3) or "
                                    f"({X.shape[0]}, {prof.shape[0]}, 3), received {P.shape}")
        first = P[0]
        T = X[1] - X[0]
        if np.min(np.abs(np.atleast_2d(first) @ T)) <= 1e-12 * np.linalg.norm(T) * np.max(
                np.linalg.norm(np.atleast_2d(first), axis=-1)):
            raise InvalidInputError("plane_normals[0]: the first construction plane contains the first "
                                    "directrix edge, so the profile cannot be projected onto it")
    return place_generatrix_jax(X, prof, theta, scale, first, up, xp=np)
