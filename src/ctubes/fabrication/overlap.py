"""Self-overlap of a flat strip: pairs of non-adjacent quads that overlap once unrolled."""

from __future__ import annotations

import numpy as np

from .geometry import triangles_overlap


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
    eps = rtol * max(size, 1e-300)
    cell = max(float(np.median(np.max(hi - lo, axis=1))) * 2.0, size / 4096.0, 1e-300)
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
    if not pairs:
        return np.zeros((0, 2), dtype=int)
    P = np.sort(np.concatenate(pairs), axis=1)
    P = np.unique(P, axis=0)
    gap = P[:, 1] - P[:, 0]
    keep = gap >= 2
    if loop:
        keep &= gap != Q - 1
    P = P[keep]
    boxes = np.all((lo[P[:, 0]] < hi[P[:, 1]] - eps) & (lo[P[:, 1]] < hi[P[:, 0]] - eps), axis=1)
    P = P[boxes]
    if not len(P):
        return np.zeros((0, 2), dtype=int)
    tri = [q[:, [0, 1, 2]], q[:, [0, 2, 3]]]
    hit = np.zeros(len(P), dtype=bool)
    for ta in tri:
        for tb in tri:
            hit |= triangles_overlap(ta[P[:, 0]], tb[P[:, 1]], eps)
    return P[hit]


def first_partner(pairs, Q: int) -> np.ndarray:
    """For each quad ``q`` the smallest ``qb > q`` overlapping it (``Q`` when none): ``(Q,)`` int array.

    A segment ``[q0, q1)`` is free of self-overlap exactly when ``min(first_partner[q0:q1]) >= q1``.
    """
    out = np.full(Q, Q, dtype=int)
    if len(pairs):
        np.minimum.at(out, pairs[:, 0], pairs[:, 1])
    return out
