"""Rigid connectors of a tube network (Fig. 21): arms ending in cross-section polygons, and their meshes.

A :class:`Connector` is described in its own (local) frame with its centre at the origin.
Arm ``a`` points along the unit vector ``directions[a]``; its end is the polygon
``polygons[a]`` (``(N, 3)``), centred at ``arm_length * directions[a]`` in the plane
orthogonal to the arm, counter-clockwise about the outward arm direction. A connector
placed in the world has a position ``Y`` and a rotation ``R``: a local point ``p`` goes
to ``Y + R p``. Rotations are parametrized by rotation vectors (axis times angle).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from ctubes import _jax  # noqa: F401  (float64)
from ctubes.errors import InvalidInputError

__all__ = [
    "arm_frame", "Connector", "connector_mesh", "place", "rotation_matrix", "rotation_matrix_jax", "rotation_vector",
]


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def arm_frame(direction, up) -> np.ndarray:
    """Right-handed frame ``(u, w, d)`` of an arm: ``d`` the arm direction, ``u`` towards ``up``.

    Parameters
    ----------
    direction : (3,) float array
    up : (3,) float array
        Not parallel to ``direction``.

    Returns
    -------
    (3, 3) float array with rows ``u, w, d``

    Examples
    --------
    >>> arm_frame([0, 0, 1.0], [1.0, 0, 0]).round(12).tolist()
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    d = _unit(direction)
    up = np.asarray(up, dtype=float)
    u = up - (up @ d) * d
    n = np.linalg.norm(u)
    if n < 1e-9 * max(np.linalg.norm(up), 1e-300):
        raise InvalidInputError(f"arm up vector {up.tolist()} is parallel to the arm direction {d.tolist()}")
    u = u / n
    return np.stack([u, np.cross(d, u), d])


@dataclass(frozen=True)
class Connector:
    """A rigid connector with ``A`` arms, in its local frame.

    Attributes
    ----------
    directions : (A, 3) float array
        Unit arm directions.
    arm_length : float
        Distance from the connector centre to each arm's end polygon.
    polygons : (A, N, 3) float array
        End polygon of each arm (local coordinates), CCW about the outward arm direction.
    hub_fraction : float
        Where along the arm (fraction of ``arm_length``) the arm meets the hub, for the mesh.
    """

    directions: np.ndarray
    arm_length: float
    polygons: np.ndarray
    hub_fraction: float = 0.45

    @property
    def num_arms(self) -> int:
        return int(self.directions.shape[0])

    @property
    def N(self) -> int:
        return int(self.polygons.shape[1])

    @property
    def centers(self) -> np.ndarray:
        """(A, 3) float array: centres of the arm end polygons (local)."""
        return self.arm_length * self.directions

    @classmethod
    def from_profile(cls, directions, ups, arm_length: float, profile, hub_fraction: float = 0.45) -> Connector:
        """Connector whose arms all end in the same planar profile.

        Parameters
        ----------
        directions : (A, 3) float array
            Arm directions (normalized here).
        ups : (A, 3) float array
            Per arm, the direction of the profile's ``u`` axis (projected orthogonally to the arm).
        arm_length : float
        profile : (N, 2) float array
            Polygon in the arm's ``(u, w)`` plane, counter-clockwise.

        Examples
        --------
        >>> from ctubes import regular_polygon
        >>> c = Connector.from_profile([[1.0, 0, 0], [0, 1, 0]], [[0, 0, 1.0]] * 2, 0.5, regular_polygon(4, 0.1))
        >>> c.polygons.shape, bool(np.allclose(c.polygons[0, :, 0], 0.5))
        ((2, 4, 3), True)
        """
        D = np.asarray(directions, dtype=float)
        U = np.asarray(ups, dtype=float)
        prof = np.asarray(profile, dtype=float)
        if D.ndim != 2 or D.shape[1] != 3 or D.shape[0] < 1:
            raise InvalidInputError(f"connector.directions: expected shape (A, 3), received {D.shape}")
        if U.shape != D.shape:
            raise InvalidInputError(f"connector.ups: expected shape {D.shape}, received {U.shape}")
        if prof.ndim != 2 or prof.shape[1] != 2 or prof.shape[0] < 3:
            raise InvalidInputError(f"connector.profile: expected shape (N, 2) with N >= 3, received {prof.shape}")
        if not (np.isfinite(arm_length) and arm_length > 0):
            raise InvalidInputError(f"connector.arm_length: expected a positive number, received {arm_length!r}")
        D = _unit(D)
        polys = []
        for d, up in zip(D, U, strict=True):
            u, w, _ = arm_frame(d, up)
            polys.append(arm_length * d + prof[:, :1] * u + prof[:, 1:2] * w)
        return cls(D, float(arm_length), np.asarray(polys), float(hub_fraction))


def rotation_matrix(omega) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues), numpy.

    Examples
    --------
    >>> rotation_matrix([0, 0, np.pi / 2]).round(12).tolist()
    [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    """
    # numpy, not the JAX version: eager JAX dispatches (and compiles) each small op, 70 ms a call
    omega = np.asarray(omega, dtype=float)
    t2 = float(omega @ omega)
    if t2 < 1e-12:
        A, B = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = np.sqrt(t2)
        A, B = np.sin(t) / t, (1.0 - np.cos(t)) / t2
    wx, wy, wz = omega
    K = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    return np.eye(3) + A * K + B * (K @ K)


def rotation_matrix_jax(omega):
    """Rotation matrix of a rotation vector ``omega (3,)``, pure JAX, smooth through ``omega = 0``."""
    t2 = jnp.sum(omega * omega)
    small = t2 < 1e-12
    t = jnp.sqrt(jnp.where(small, 1.0, t2))
    # Taylor series near zero keep value and gradient exact at the identity
    A = jnp.where(small, 1.0 - t2 / 6.0, jnp.sin(t) / t)
    B = jnp.where(small, 0.5 - t2 / 24.0, (1.0 - jnp.cos(t)) / jnp.where(small, 1.0, t2))
    wx, wy, wz = omega[0], omega[1], omega[2]
    K = jnp.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    return jnp.eye(3) + A * K + B * (K @ K)


def rotation_vector(R) -> np.ndarray:
    """Rotation vector of a rotation matrix (inverse of :func:`rotation_matrix` for angles below pi).

    Examples
    --------
    >>> bool(np.allclose(rotation_vector(rotation_matrix([0.1, -0.2, 0.3])), [0.1, -0.2, 0.3]))
    True
    """
    R = np.asarray(R, dtype=float)
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(c))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-12:
        return 0.5 * v
    if np.pi - angle < 1e-6:
        # near a half turn the antisymmetric part vanishes: axis from the symmetric part
        S = (R + np.eye(3)) / 2.0
        axis = S[np.argmax(np.diag(S))]
        axis = axis / np.linalg.norm(axis)
        return angle * axis
    return angle * v / (2.0 * np.sin(angle))


def place(connector: Connector, position, rotation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World arm centres ``(A, 3)``, arm directions ``(A, 3)`` and end polygons ``(A, N, 3)``.

    Parameters
    ----------
    connector : Connector
    position : (3,) float array
    rotation : (3, 3) float array
    """
    Y, R = np.asarray(position, dtype=float), np.asarray(rotation, dtype=float)
    return Y + connector.centers @ R.T, connector.directions @ R.T, Y + connector.polygons @ R.T


def connector_mesh(connector: Connector, position=(0.0, 0.0, 0.0), rotation=None) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of a connector: a convex hub and one prism per arm ending in its polygon.

    The arm prisms run from the hub (at ``hub_fraction`` of the arm length) to the end
    polygon, which is open: the tube continues there.

    Parameters
    ----------
    connector : Connector
    position : (3,) float array
    rotation : (3, 3) float array, optional
        Identity by default.

    Returns
    -------
    points : (P, 3) float array
    triangles : (T, 3) int array

    Examples
    --------
    >>> from ctubes import regular_polygon
    >>> dirs = np.eye(3)[[0, 1, 2]] * [1, 1, 1]
    >>> c = Connector.from_profile(np.vstack([dirs, -dirs]), [[0, 1, 1.0]] * 6, 1.0, regular_polygon(4, 0.2))
    >>> pts, tris = connector_mesh(c)
    >>> pts.shape[1], tris.shape[1], int(tris.max()) < len(pts)
    (3, 3, True)
    """
    from scipy.spatial import ConvexHull

    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    A, N = connector.num_arms, connector.N
    ends = connector.polygons
    inner = connector.hub_fraction * connector.arm_length * connector.directions[:, None, :] + (
        ends - connector.centers[:, None, :])
    pts_local = np.concatenate([inner.reshape(-1, 3), ends.reshape(-1, 3)])
    tris = []
    hull_pts = inner.reshape(-1, 3)
    if A * N >= 4:
        hull = ConvexHull(hull_pts)
        tris.extend(hull.simplices.tolist())
    base_end = A * N
    for a in range(A):
        for i in range(N):
            i1 = (i + 1) % N
            p0, p1 = a * N + i, a * N + i1
            q0, q1 = base_end + a * N + i, base_end + a * N + i1
            tris.append([p0, p1, q1])
            tris.append([p0, q1, q0])
    pts = np.asarray(position, dtype=float) + pts_local @ R.T
    return pts, np.asarray(tris, dtype=int)
