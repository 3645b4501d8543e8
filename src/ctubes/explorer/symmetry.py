"""Symmetric editing: dragging one control point moves its images under the design's symmetry.

The images are found geometrically (the control point nearest to each rotated or
mirrored copy), so any symmetric set of control points works, whatever its
indexing. The optimizer enforces symmetry exactly by a change of variables
(section 4.2); in the page it only has to keep a symmetric design symmetric.
"""

from __future__ import annotations

import numpy as np

__all__ = ["AffineMap", "images", "reflection", "rotation", "symmetric_move", "symmetry_maps"]


def rotation(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` about the unit vector along ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def reflection(normal) -> np.ndarray:
    """(3, 3) reflection in the plane through the origin with normal ``normal``."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    return np.eye(3) - 2.0 * np.outer(n, n)


class AffineMap:
    """``p -> center + R (p - center)``; ``R @ p`` style call via :meth:`__matmul__` for readability."""

    def __init__(self, R: np.ndarray, center):
        self.R = np.asarray(R, dtype=float)
        self.center = np.asarray(center, dtype=float)

    def __matmul__(self, p):
        return self.center + self.R @ (np.asarray(p, dtype=float) - self.center)


def symmetry_maps(kind: str, order: int = 2, axis=(0.0, 0.0, 1.0), center=(0.0, 0.0, 0.0),
                  plane_normal=(1.0, 0.0, 0.0)) -> list[AffineMap]:
    """Maps of the symmetry group other than the identity.

    For a rotation the sense (about +axis or -axis) does not matter: the group is the same.
    """
    if kind == "rotation":
        return [AffineMap(rotation(axis, 2 * np.pi * m / order), center) for m in range(1, int(order))]
    if kind == "mirror":
        return [AffineMap(reflection(plane_normal), center)]
    return []


def images(points, k: int, kind: str, order: int = 2, axis=(0.0, 0.0, 1.0), center=(0.0, 0.0, 0.0),
           plane_normal=(1.0, 0.0, 0.0)) -> list[tuple[int, AffineMap]]:
    """Control points that are images of point ``k``: ``[(index, map), ...]`` (map sends ``k`` to it).

    Parameters
    ----------
    points : (K, 3) float array
    k : int
    kind : str
        ``"none"``, ``"rotation"`` (order ``order`` about ``axis`` through ``center``) or ``"mirror"``
        (the plane through ``center`` with normal ``plane_normal``).
    order : int

    Examples
    --------
    >>> Q = np.array([[1.0, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    >>> [j for j, _ in images(Q, 0, "rotation", 4)]
    [1, 2, 3]
    >>> [j for j, _ in images(Q, 1, "mirror")]
    [1]
    """
    Q = np.asarray(points, dtype=float)
    out = []
    for R in symmetry_maps(kind, order, axis, center, plane_normal):
        target = R @ Q[k]
        j = int(np.argmin(np.linalg.norm(Q - target, axis=1)))
        out.append((j, R))
    return out


def symmetric_move(points, k: int, position, kind: str, order: int = 2, partners=None, axis=(0.0, 0.0, 1.0),
                   center=(0.0, 0.0, 0.0), plane_normal=(1.0, 0.0, 0.0)) -> np.ndarray:
    """Move control point ``k`` to ``position`` and its images accordingly.

    Parameters
    ----------
    points : (K, 3) float array
    k : int
    position : (3,) float array
    kind, order, axis, center, plane_normal : see :func:`images`
    partners : list of (int, (3, 3) array), optional
        Precomputed :func:`images` (at drag start, so they do not change during the drag).

    Returns
    -------
    (K, 3) float array

    Examples
    --------
    >>> Q = np.array([[1.0, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    >>> symmetric_move(Q, 0, [2.0, 0, 0.5], "rotation", 4).round(6).tolist()[2]
    [-2.0, 0.0, 0.5]
    """
    Q = np.array(points, dtype=float)
    p = np.asarray(position, dtype=float)
    partners = images(Q, k, kind, order, axis, center, plane_normal) if partners is None else partners
    if any(j == k for j, _ in partners) and kind == "mirror":
        n = np.asarray(plane_normal, dtype=float) / np.linalg.norm(plane_normal)
        p = p - ((p - np.asarray(center, dtype=float)) @ n) * n  # a point on the mirror plane stays on it
    Q[k] = p
    for j, R in partners:
        if j != k:
            Q[j] = R @ p
    return Q
