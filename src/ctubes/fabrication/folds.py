"""Fold lines: how much each ruling bends, mountain or valley as seen on the drawn face, which to score.

A ruling between two quads is a fold by the angle between their normals. Seen from the
drawn face (:mod:`ctubes.fabrication.sides`), it is a valley when the next quad rises
towards the viewer and a mountain otherwise (the paper-craft convention of Pepakura and
Blender's Export Paper Model: valleys dashed, mountains dash-dotted). Folds under
``min_fold_angle`` need no score; score lines closer than two kerfs would burn through,
so only the stronger of such a pair is kept.
"""

from __future__ import annotations

import numpy as np

from ctubes.fabrication.sides import drawn_normals

__all__ = ["fold_angles", "segment_distances", "thin_folds"]


def fold_angles(near, far, centre, inside: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Fold angle (degrees) and valley flag of the rulings between consecutive quads.

    Parameters
    ----------
    near, far : (Q, 2, 3) float arrays
        3D rulings of consecutive quads; quad ``q`` ends on the ruling quad ``q + 1`` starts on.
    centre : (Q, 3) float array
        A point inside the tube for each quad.
    inside : bool
        The drawn face is the tube's inside.

    Returns
    -------
    angle : (Q - 1,) float array
    valley : (Q - 1,) bool array

    Examples
    --------
    Two unit squares at a right angle, the centre in the crook, seen from inside: a 90 degree valley.

    >>> near = np.array([[[0.0, 0, 0], [0, 1, 0]], [[1.0, 0, 0], [1, 1, 0]]])
    >>> far = np.array([[[1.0, 0, 0], [1, 1, 0]], [[1.0, 0, 1], [1, 1, 1]]])
    >>> a, v = fold_angles(near, far, np.full((2, 3), [0.5, 0.5, 0.5]))
    >>> round(float(a[0]), 6), bool(v[0])
    (90.0, True)
    """
    n = drawn_normals(near, far, centre, inside)
    cos = np.clip(np.einsum("qk,qk->q", n[:-1], n[1:]), -1.0, 1.0)
    mid = 0.25 * (near.sum(axis=1) + far.sum(axis=1))
    hinge = 0.5 * (far[:-1, 0] + far[:-1, 1])
    valley = np.einsum("qk,qk->q", mid[1:] - hinge, n[:-1]) > 0
    return np.degrees(np.arccos(cos)), valley


def segment_distances(p0, p1, q0, q1) -> np.ndarray:
    """Distances between 2D segments ``p0 p1 (K, 2)`` and ``q0 q1 (K, 2)`` that do not cross, row by row.

    >>> float(segment_distances(np.array([[0.0, 0]]), np.array([[1.0, 0]]), np.array([[0.0, 1]]),
    ...                         np.array([[1.0, 2]]))[0])
    1.0
    """
    def point_segment(p, a, b):
        ab = b - a
        t = np.clip(np.einsum("kd,kd->k", p - a, ab) / np.maximum(np.einsum("kd,kd->k", ab, ab), 1e-300), 0, 1)
        return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)

    return np.minimum.reduce([point_segment(p0, q0, q1), point_segment(p1, q0, q1), point_segment(q0, p0, p1),
                              point_segment(q1, p0, p1)])


def thin_folds(lines, angles, min_angle: float, min_gap: float, window: int = 12) -> np.ndarray:
    """Which fold lines to score: bent at least ``min_angle`` and no closer than ``min_gap`` to a stronger one.

    Parameters
    ----------
    lines : (K, 2, 2) float array
        Straight fold lines in order along the part (rulings never cross, so only lines
        within ``window`` places of each other can come close).
    angles : (K,) float array
        Their fold angles, degrees.

    Returns
    -------
    (K,) bool array

    Examples
    --------
    >>> L = np.array([[[0.0, 0], [0, 1]], [[0.1, 0], [0.1, 1]], [[2.0, 0], [2, 1]], [[3.0, 0], [3, 1]]])
    >>> thin_folds(L, np.array([5.0, 9.0, 20.0, 0.5]), 1.0, 0.3).tolist()
    [False, True, True, False]
    """
    L = np.asarray(lines, dtype=float).reshape(-1, 2, 2)
    a = np.asarray(angles, dtype=float)
    keep = a >= min_angle
    if min_gap <= 0 or len(L) < 2:
        return keep
    kept = np.zeros(len(L), bool)
    for k in np.argsort(-a, kind="stable"):
        if not keep[k]:
            continue
        lo, hi = max(k - window, 0), min(k + window + 1, len(L))
        near = np.flatnonzero(kept[lo:hi]) + lo
        if len(near):
            d = segment_distances(np.repeat(L[k:k + 1, 0], len(near), 0), np.repeat(L[k:k + 1, 1], len(near), 0),
                                  L[near, 0], L[near, 1])
            if (d < min_gap).any():
                continue
        kept[k] = True
    return kept
