"""Self-overlap of a flat strip: pairs of non-adjacent quads that overlap once unrolled."""

from __future__ import annotations

import numpy as np

from ctubes.fabrication.geometry import triangles_overlap
from ctubes.tolerances import TINY

__all__ = ["convex_overlap", "first_partner", "folded_quads", "self_overlaps"]


def _grid_pairs(lo, hi, size: float) -> list:
    """Candidate pairs ``(a, b)`` of boxes ``[lo, hi]`` that share a grid cell, as a list of ``(k, 2)`` arrays."""
    # Cells of about a quad's area: long thin quads then share cells with few others.
    ext = hi - lo
    cell = max(1.5 * float(np.sqrt(np.median(ext[:, 0] * ext[:, 1]))), float(np.median(ext.max(axis=1))) / 8,
               size / 4096.0, TINY)
    i0 = np.floor((lo - lo.min(axis=0)) / cell).astype(np.int64)
    i1 = np.floor((hi - lo.min(axis=0)) / cell).astype(np.int64)
    span = i1 - i0 + 1
    keys, owners = [], []
    ny_total = int(i1[:, 1].max()) + 2
    for dx in range(int(span[:, 0].max())):
        for dy in range(int(span[:, 1].max())):
            ok = (dx < span[:, 0]) & (dy < span[:, 1])
            keys.append((i0[ok, 0] + dx) * ny_total + (i0[ok, 1] + dy))
            owners.append(np.flatnonzero(ok))
    keys = np.concatenate(keys)
    owners = np.concatenate(owners)
    order = np.lexsort((owners, keys))
    keys, owners = keys[order], owners[order]
    pairs = []
    for off in range(1, len(keys)):
        same = keys[off:] == keys[:-off]
        if not same.any():
            break
        pairs.append(np.stack([owners[:-off][same], owners[off:][same]], axis=1))
    return pairs


def self_overlaps(quads, loop: bool = False, rtol: float = 1e-9) -> np.ndarray:
    """Pairs of quads of one flat strip that overlap, neighbours excluded.

    Candidate pairs come from a uniform grid of cells about the size of a quad,
    so the cost grows with the number of quads, not its square.

    Parameters
    ----------
    quads : (Q, 4, 2) float array
        Flat quads in order along the strip (quad ``q`` shares a ruling with ``q + 1``).
    loop : bool
        Quads ``0`` and ``Q - 1`` are neighbours too.
    rtol : float
        Overlap depth, relative to the strip's size, below which quads only touch.

    Returns
    -------
    (P, 2) int array
        Sorted pairs ``(qa, qb)``, ``qa < qb``.

    Examples
    --------
    >>> sq = lambda x, y: [[x, y], [x + 1, y], [x + 1, y + 1], [x, y + 1]]
    >>> self_overlaps(np.array([sq(0, 0), sq(0, 1), sq(0, 2), sq(0.5, 0.5)], dtype=float)).tolist()
    [[0, 3], [1, 3]]
    """
    q = np.asarray(quads, dtype=float)
    Q = len(q)
    if Q < 3:
        return np.zeros((0, 2), dtype=int)
    lo, hi = q.min(axis=1), q.max(axis=1)
    size = float(np.max(hi.max(axis=0) - lo.min(axis=0)))
    eps = rtol * max(size, TINY)
    # Cells of about a quad's area: long thin quads then share cells with few others.
    pairs = _grid_pairs(lo, hi, size)
    if not pairs:
        return np.zeros((0, 2), dtype=int)
    P = np.sort(np.concatenate(pairs), axis=1)
    gap = P[:, 1] - P[:, 0]
    keep = gap >= 2
    if loop:
        keep &= gap != Q - 1
    code = np.unique(P[keep, 0].astype(np.int64) * Q + P[keep, 1])
    P = np.stack([code // Q, code % Q], axis=1)
    boxes = np.all((lo[P[:, 0]] < hi[P[:, 1]] - eps) & (lo[P[:, 1]] < hi[P[:, 0]] - eps), axis=1)
    P = P[boxes]
    if not len(P):
        return np.zeros((0, 2), dtype=int)
    convex = _is_convex(q)
    both = convex[P[:, 0]] & convex[P[:, 1]]
    hit = np.zeros(len(P), dtype=bool)
    if both.any():
        hit[both] = convex_overlap(q[P[both, 0]], q[P[both, 1]], eps)
    rest = ~both
    if rest.any():
        tri = [q[:, [0, 1, 2]], q[:, [0, 2, 3]]]
        for ta in tri:
            for tb in tri:
                hit[rest] |= triangles_overlap(ta[P[rest, 0]], tb[P[rest, 1]], eps)
    return P[hit]


def _is_convex(q) -> np.ndarray:
    """Whether each quad ``(Q, 4, 2)`` is convex (all turns the same way)."""
    e = np.roll(q, -1, axis=1) - q
    turn = e[:, :, 0] * np.roll(e, -1, axis=1)[:, :, 1] - e[:, :, 1] * np.roll(e, -1, axis=1)[:, :, 0]
    return np.all(turn > 0, axis=1) | np.all(turn < 0, axis=1)


def convex_overlap(A, B, eps: float = 0.0) -> np.ndarray:
    """Whether convex polygons ``A (K, n, 2)`` and ``B (K, m, 2)`` overlap by more than ``eps`` (separating axes).

    >>> sq = np.array([[[0, 0], [1, 0], [1, 1], [0, 1]]], dtype=float)
    >>> convex_overlap(sq, sq + 0.5).tolist(), convex_overlap(sq, sq + 1.0).tolist()
    ([True], [False])
    """
    separated = np.zeros(len(A), dtype=bool)
    for T in (A, B):
        e = np.roll(T, -1, axis=1) - T
        n = np.stack([-e[..., 1], e[..., 0]], axis=-1)
        n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), TINY)
        pa = np.einsum("kvd,kad->kav", A, n)
        pb = np.einsum("kvd,kad->kav", B, n)
        separated |= np.any((pa.max(axis=2) <= pb.min(axis=2) + eps) | (pb.max(axis=2) <= pa.min(axis=2) + eps),
                            axis=1)
    return ~separated


def folded_quads(quads) -> np.ndarray:
    """Flat quads that are folded over: a triangle of the quad turns against the strip's orientation.

    Happens where the 3D strip crosses its edge of regression (a gluing edge runs
    backwards, eq. (8)); neighbouring quads then overlap and no cut between quads
    can help.

    Parameters
    ----------
    quads : (Q, 4, 2) float array

    Returns
    -------
    (F,) int array of quad indices

    Examples
    --------
    >>> q = np.array([[[0, 0], [1, 0], [1, 1], [0, 1]], [[0, 1], [1, 1], [0.2, 0.5], [0, 2]]], dtype=float)
    >>> folded_quads(q).tolist()
    [1]
    """
    q = np.asarray(quads, dtype=float)

    def area(a, b, c):
        return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))

    t1 = area(q[:, 0], q[:, 1], q[:, 2])
    t2 = area(q[:, 0], q[:, 2], q[:, 3])
    sign = np.sign(np.sum(t1 + t2)) or 1.0
    scale = np.maximum(np.abs(t1) + np.abs(t2), TINY)
    return np.flatnonzero((sign * t1 < -1e-12 * scale) | (sign * t2 < -1e-12 * scale))


def first_partner(pairs, Q: int) -> np.ndarray:
    """For each quad ``q`` the smallest ``qb > q`` overlapping it (``Q`` when none): ``(Q,)`` int array.

    A segment ``[q0, q1)`` is free of self-overlap exactly when ``min(first_partner[q0:q1]) >= q1``.
    """
    out = np.full(Q, Q, dtype=int)
    if len(pairs):
        np.minimum.at(out, pairs[:, 0], pairs[:, 1])
    return out
