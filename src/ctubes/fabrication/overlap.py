"""Self-overlap of a flat strip: pairs of non-adjacent quads that overlap once unrolled."""

from __future__ import annotations

import numpy as np
import shapely

from ctubes.tolerances import TINY

__all__ = ["first_partner", "folded_quads", "overlap_widths", "self_overlaps"]


def overlap_widths(A, B) -> np.ndarray:
    """How deep polygons ``A (K,)`` and ``B (K,)`` (shapely) overlap: ``2 area / perimeter`` of ``A ∩ B``, ``(K,)``.

    That is the width of a thin sliver of overlap (and half the side of a square one); zero where
    they only touch or are apart.

    >>> sq = lambda x: shapely.box(x, 0, x + 1, 1)
    >>> overlap_widths(np.array([sq(0), sq(0)]), np.array([sq(0.9), sq(1)])).round(6).tolist()
    [0.090909, 0.0]
    """
    inter = shapely.intersection(A, B)
    perimeter = shapely.length(inter)
    return np.where(perimeter > 0, 2.0 * shapely.area(inter) / np.maximum(perimeter, TINY), 0.0)


def self_overlaps(quads, loop: bool = False, rtol: float = 1e-9) -> np.ndarray:
    """Pairs of quads of one flat strip that overlap, neighbours excluded.

    Candidate pairs are those that meet (an STRtree query), so the cost grows with the
    number of quads, not its square; a pair overlaps when :func:`overlap_widths` exceeds
    ``rtol`` times the strip's size. A quad that is folded over (a bow tie, see
    :func:`folded_quads`) counts as the area it covers (``shapely.make_valid``).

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
    none = np.zeros((0, 2), dtype=int)
    if Q < 3:
        return none
    lo, hi = q.min(axis=1), q.max(axis=1)
    eps = rtol * max(float(np.max(hi.max(axis=0) - lo.min(axis=0))), TINY)
    polys = shapely.polygons(q)
    # Pairs of quads that meet at all (the tree's prepared test); neighbours meet along their ruling.
    a, b = shapely.STRtree(polys).query(polys, predicate="intersects")
    gap = b - a
    keep = gap >= 2  # each unordered pair once, neighbours (and each quad with itself) out
    if loop:
        keep &= gap != Q - 1
    a, b = a[keep], b[keep]
    # Boxes that overlap by less than eps cannot hold an overlap deeper than eps.
    deep = np.all((lo[a] < hi[b] - eps) & (lo[b] < hi[a] - eps), axis=1)
    a, b = a[deep], b[deep]
    if not len(a):
        return none
    used = np.unique(np.concatenate([a, b]))
    bad = used[~shapely.is_valid(polys[used])]
    polys[bad] = shapely.make_valid(polys[bad])
    hit = overlap_widths(polys[a], polys[b]) > eps
    a, b = a[hit], b[hit]
    order = np.lexsort((b, a))
    return np.stack([a[order], b[order]], axis=1).astype(int)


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

    # Orientation of thousands of triangles, one 2 x 2 determinant each: numpy, not a shapely polygon per triangle.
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
