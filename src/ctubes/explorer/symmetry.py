"""Symmetric editing: dragging one control point moves its images under the design's symmetry.

The images are found geometrically (the control point nearest to each rotated or
mirrored copy), so any symmetric set of control points works, whatever its
indexing. The optimizer enforces symmetry exactly by a change of variables
(section 4.2); in the page it only has to keep a symmetric design symmetric.
"""

from __future__ import annotations

import numpy as np


def rotation_z(angle: float) -> np.ndarray:
    """(3, 3) rotation about the z axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


MIRROR_X = np.diag([-1.0, 1.0, 1.0])


def symmetry_maps(kind: str, order: int = 2, points=None) -> list[np.ndarray]:
    """Linear maps of the symmetry group other than the identity.

    For a rotation the sense (about +z or -z) does not matter: the group is the same.
    """
    if kind == "rotation":
        return [rotation_z(2 * np.pi * m / order) for m in range(1, int(order))]
    if kind == "mirror":
        return [MIRROR_X]
    return []


def images(points, k: int, kind: str, order: int = 2) -> list[tuple[int, np.ndarray]]:
    """Control points that are images of point ``k``: ``[(index, map), ...]`` (map sends ``k`` to it).

    Parameters
    ----------
    points : (K, 3) float array
    k : int
    kind : str
        ``"none"``, ``"rotation"`` (about z) or ``"mirror"`` (plane x = 0).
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
    for R in symmetry_maps(kind, order):
        target = R @ Q[k]
        j = int(np.argmin(np.linalg.norm(Q - target, axis=1)))
        out.append((j, R))
    return out


def symmetric_move(points, k: int, position, kind: str, order: int = 2, partners=None) -> np.ndarray:
    """Move control point ``k`` to ``position`` and its images accordingly.

    Parameters
    ----------
    points : (K, 3) float array
    k : int
    position : (3,) float array
    kind, order : see :func:`images`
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
    partners = images(Q, k, kind, order) if partners is None else partners
    if any(j == k for j, _ in partners) and kind == "mirror":
        p = p.copy()
        p[0] = 0.0  # a point on the mirror plane stays on it
    Q[k] = p
    for j, R in partners:
        if j != k:
            Q[j] = R @ p
    return Q
