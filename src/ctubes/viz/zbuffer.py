"""Which triangle is in front at each pixel: Pillow's polygon fill in depth order, then an exact depth test where
the order is in doubt.

A tube is thousands of small triangles; testing every pixel of every triangle's bounding box in numpy costs
about 0.1 s per megapixel. Pillow fills them in C, farthest first (painter's algorithm, by mean depth), which is
right wherever overlapping triangles lie one behind the other. It is wrong only where two of them overlap on
screen and in depth: strips that pass through each other, the parts of an exploded view, a strip folding over
itself at a silhouette. Those triangles (found on a grid of screen tiles) get a z-buffer test pixel by pixel on
top of the painted picture, so the result is that of a full z-buffer.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

__all__ = ["depth_conflicts", "front_triangles"]

#: Side of the screen tiles in which :func:`depth_conflicts` looks for overlapping triangles, in pixels.
TILE = 96
#: Candidate pixels tested at once by the exact pass (bounds its memory to about 10 MB).
_CHUNK = 1 << 16
#: Barycentric tolerance of the exact inside test: a pixel centre on an edge is inside.
_INSIDE = -1e-9


def front_triangles(X, Y, Z, W: int, H: int):
    """The triangle in front at every pixel of a ``W x H`` image, and a function giving its depth.

    Parameters
    ----------
    X, Y, Z : (T, 3) float arrays
        The triangles' corners in pixels (pixel ``(i, j)`` covers ``[i, i + 1) x [j, j + 1)``) and their depth
        (larger is nearer).
    W, H : int

    Returns
    -------
    owner : (H * W,) int32
        Index of the front triangle at each pixel (row-major), -1 where there is none.
    depth_at : callable
        Flat pixel indices ``(k,)`` int to the depth of their front triangle at their centres ``(k,)``, -inf
        where there is none. Computed on demand: most pictures need it at a few thousand pixels.

    Examples
    --------
    >>> X = np.array([[0.0, 8, 0], [0, 8, 8]]); Y = np.array([[0.0, 0, 8], [0, 0, 8]])
    >>> owner, depth_at = front_triangles(X, Y, np.array([[0.0, 0, 0], [1, 1, 1]]), 8, 8)
    >>> int(owner[8 * 1 + 6]), float(depth_at([8 * 1 + 6])[0]), int(owner[8 * 6 + 1])  # the nearer where both are
    (1, 1.0, 0)
    """
    X, Y, Z = (np.asarray(A, dtype=float) for A in (X, Y, Z))
    area = (X[:, 1] - X[:, 0]) * (Y[:, 2] - Y[:, 0]) - (X[:, 2] - X[:, 0]) * (Y[:, 1] - Y[:, 0])
    tri = np.flatnonzero(np.abs(area) > 1e-12)
    index = Image.new("I", (W, H), -1)
    draw = ImageDraw.Draw(index)
    corners = np.stack([X - 0.5, Y - 0.5], axis=-1).tolist()  # Pillow centres pixel (0, 0) on (0, 0)
    for t in tri[np.argsort(Z[tri].mean(axis=1), kind="stable")].tolist():
        draw.polygon([tuple(c) for c in corners[t]], fill=t)
    owner = np.array(index, dtype=np.int32).ravel()
    # per triangle, z = z0 + bx x + by y on its plane, clamped to its corners' depths (Pillow also fills pixels an
    # edge only grazes); entry 0 stands for no triangle
    safe = np.where(area != 0, area, 1.0)
    bx = np.r_[0.0, ((Z[:, 1] - Z[:, 0]) * (Y[:, 2] - Y[:, 0]) - (Z[:, 2] - Z[:, 0]) * (Y[:, 1] - Y[:, 0])) / safe]
    by = np.r_[0.0, ((X[:, 1] - X[:, 0]) * (Z[:, 2] - Z[:, 0]) - (X[:, 2] - X[:, 0]) * (Z[:, 1] - Z[:, 0])) / safe]
    z0 = np.r_[-np.inf, Z[:, 0] - bx[1:] * X[:, 0] - by[1:] * Y[:, 0]]
    zlo, zhi = np.r_[-np.inf, Z.min(axis=1)], np.r_[-np.inf, Z.max(axis=1)]

    def depth_at(pix):
        pix = np.asarray(pix, dtype=np.int64)
        k = owner[pix] + 1
        return np.clip(z0[k] + bx[k] * (pix % W + 0.5) + by[k] * (pix // W + 0.5), zlo[k], zhi[k])

    doubt = depth_conflicts(X[tri], Y[tri], Z[tri])
    if len(doubt):
        _depth_test(X, Y, Z, area, tri[doubt], depth_at, owner, W, H)
    return owner, depth_at


def depth_conflicts(X, Y, Z, tile: float = TILE) -> np.ndarray:
    """Triangles that overlap another on screen and in depth, sharing no corner with it: ``(k,)`` sorted indices.

    Painting by mean depth may get exactly these wrong. Two triangles are compared when their bounding boxes
    share a ``tile`` x ``tile`` pixel tile and overlap; those sharing a corner (same position on screen) are
    neighbours on a surface and are left alone.
    """
    X, Y, Z = (np.asarray(A, dtype=float) for A in (X, Y, Z))
    if len(X) < 2:
        return np.zeros(0, dtype=int)
    lo_x, hi_x = np.floor(X.min(axis=1) / tile).astype(int), np.floor(X.max(axis=1) / tile).astype(int)
    lo_y, hi_y = np.floor(Y.min(axis=1) / tile).astype(int), np.floor(Y.max(axis=1) / tile).astype(int)
    nx, ny = hi_x - lo_x + 1, hi_y - lo_y + 1
    t = np.repeat(np.arange(len(X)), nx * ny)
    k = np.arange(len(t)) - np.repeat(np.cumsum(nx * ny) - nx * ny, nx * ny)
    cell = (lo_y[t] + k // nx[t]) * (int(hi_x.max()) + 2) + lo_x[t] + k % nx[t]
    order = np.lexsort((t, cell))
    cell, t = cell[order], t[order]
    # every pair within a cell: the element at position p of a group of g pairs with the g - 1 - p after it
    start = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
    size = np.diff(np.r_[start, len(cell)])
    pos = np.arange(len(cell)) - np.repeat(start, size)
    after = np.repeat(size, size) - 1 - pos
    a = np.repeat(np.arange(len(cell)), after)
    b = a + 1 + np.arange(len(a)) - np.repeat(np.cumsum(after) - after, after)
    a, b = t[a], t[b]
    overlap = np.ones(len(a), dtype=bool)
    for A in (X, Y, Z):
        lo, hi = A.min(axis=1), A.max(axis=1)
        overlap &= (lo[a] <= hi[b]) & (lo[b] <= hi[a])
    a, b = a[overlap], b[overlap]
    shared = np.zeros(len(a), dtype=bool)
    for i in range(3):
        for j in range(3):
            shared |= (X[a, i] == X[b, j]) & (Y[a, i] == Y[b, j])
    a, b = a[~shared], b[~shared]
    hit = _overlap_2d(X[a], Y[a], X[b], Y[b])
    a, b = a[hit], b[hit]
    # which of the two is in front where they overlap: a's corners all behind b's plane (or all in front), or
    # b's corners all in front of a's (or behind); neither means their planes cross there
    eps = 1e-9 * max(float(np.ptp(Z)), 1e-300)
    sa = Z[a] - _plane_at(X, Y, Z, b, X[a], Y[a])
    sb = Z[b] - _plane_at(X, Y, Z, a, X[b], Y[b])
    a_front = np.all(sa >= -eps, axis=1) | np.all(sb <= eps, axis=1)
    b_front = np.all(sa <= eps, axis=1) | np.all(sb >= -eps, axis=1)
    mean = Z.mean(axis=1)
    a_later = (mean[a] > mean[b]) | ((mean[a] == mean[b]) & (a > b))  # painted over b (a stable sort by mean)
    wrong = ~((a_front & a_later) | (b_front & ~a_later))
    return np.unique(np.concatenate([a[wrong], b[wrong]]))


def _plane_at(X, Y, Z, t, x, y) -> np.ndarray:
    """Depth of the planes of triangles ``t (n,)`` at points ``x, y (n, k)``."""
    dx1, dy1, dz1 = X[t, 1] - X[t, 0], Y[t, 1] - Y[t, 0], Z[t, 1] - Z[t, 0]
    dx2, dy2, dz2 = X[t, 2] - X[t, 0], Y[t, 2] - Y[t, 0], Z[t, 2] - Z[t, 0]
    area = dx1 * dy2 - dx2 * dy1
    bx, by = (dz1 * dy2 - dz2 * dy1) / area, (dx1 * dz2 - dx2 * dz1) / area
    return Z[t, :1] + bx[:, None] * (x - X[t, :1]) + by[:, None] * (y - Y[t, :1])


def _overlap_2d(Xa, Ya, Xb, Yb) -> np.ndarray:
    """Whether triangles ``a`` and ``b`` (corners ``(n, 3)`` each) overlap on screen: no edge of either separates
    them (separating axis theorem), with a pixel's tolerance."""
    apart = np.zeros(len(Xa), dtype=bool)
    for (PX, PY), (QX, QY) in (((Xa, Ya), (Xb, Yb)), ((Xb, Yb), (Xa, Ya))):
        for i in range(3):
            j = (i + 1) % 3
            nx, ny = PY[:, j] - PY[:, i], PX[:, i] - PX[:, j]
            length = np.maximum(np.hypot(nx, ny), 1e-12)
            p = (nx[:, None] * PX + ny[:, None] * PY) / length[:, None]
            q = (nx[:, None] * QX + ny[:, None] * QY) / length[:, None]
            apart |= (q.min(axis=1) > p.max(axis=1) + 1.0) | (q.max(axis=1) < p.min(axis=1) - 1.0)
    return ~apart


def _depth_test(X, Y, Z, area, tri, depth_at, owner, W: int, H: int) -> None:
    """Let triangles ``tri`` take every pixel whose centre they cover (barycentric coordinates >= -1e-9) nearer
    than ``depth_at`` says; ``owner`` is updated in place, the first of equally near ones winning."""
    x0 = np.clip(np.floor(X[tri].min(axis=1)).astype(int), 0, W - 1)
    x1 = np.clip(np.ceil(X[tri].max(axis=1)).astype(int), 0, W - 1)
    y0 = np.clip(np.floor(Y[tri].min(axis=1)).astype(int), 0, H - 1)
    y1 = np.clip(np.ceil(Y[tri].max(axis=1)).astype(int), 0, H - 1)
    rows = y1 - y0 + 1
    r_of = np.repeat(np.arange(len(tri)), rows)  # one entry per (triangle, pixel row of its bounding box)
    rt = tri[r_of]
    ry = y0[r_of] + np.arange(len(rt)) - np.repeat(np.cumsum(rows) - rows, rows)
    lo, hi = _row_spans(X[rt], Y[rt], ry + 0.5)
    lo = np.clip(np.ceil(lo - 0.5) - 1, x0[r_of], x1[r_of] + 1).astype(int)
    hi = np.clip(np.floor(hi - 0.5) + 1, x0[r_of] - 1, x1[r_of]).astype(int)
    count = np.maximum(hi - lo + 1, 0)
    # per row: the corners, their heights over the row's pixel centres, the area and the depths
    Xr, Zr, Ar, ar = X[rt], Z[rt], Y[rt] - (ry + 0.5)[:, None], area[rt]
    ends = np.cumsum(count)
    first = 0
    while first < len(rt):
        last = max(int(np.searchsorted(ends, ends[first] - count[first] + _CHUNK, side="right")), first + 1)
        sel, n = slice(first, last), count[first:last]
        col = np.arange(int(n.sum())) + np.repeat(lo[sel] - (np.cumsum(n) - n), n)
        gx = col + 0.5
        x0_, x1_, x2_ = (np.repeat(Xr[sel, k], n) for k in range(3))
        a0_, a1_, a2_ = (np.repeat(Ar[sel, k], n) for k in range(3))
        a = np.repeat(ar[sel], n)
        w0 = ((x1_ - gx) * a2_ - (x2_ - gx) * a1_) / a
        w1 = ((x2_ - gx) * a0_ - (x0_ - gx) * a2_) / a
        w2 = 1.0 - w0 - w1
        inside = np.flatnonzero((w0 >= _INSIDE) & (w1 >= _INSIDE) & (w2 >= _INSIDE))
        r = np.repeat(np.arange(first, last), n)[inside]
        z = w0[inside] * Zr[r, 0] + w1[inside] * Zr[r, 1] + w2[inside] * Zr[r, 2]
        pix = col[inside] + ry[r] * W
        t = rt[r]
        if not len(pix):
            first = last
            continue
        # the chunk's nearest depth at each pixel it touches (a few rows of the image)
        base = int(pix.min())
        nearest = np.full(int(pix.max()) - base + 1, -np.inf)
        np.maximum.at(nearest, pix - base, z)
        win = (z == nearest[pix - base]) & (z > depth_at(pix))
        owner[pix[win]] = np.iinfo(np.int32).max  # nearer triangles came in this chunk: the first of them wins
        np.minimum.at(owner, pix[win], t[win].astype(np.int32))
        first = last


def _row_spans(X, Y, yc) -> tuple[np.ndarray, np.ndarray]:
    """Where the horizontal line ``y = yc`` enters and leaves each triangle ``X, Y (R, 3)``: ``(R,)`` each.

    ``-inf, inf`` (test the whole row) where the line misses the triangle by less than 1e-3 pixel, which the
    tolerance of the inside test may still reach, or the triangle has an almost horizontal edge, whose crossing
    moves by more than a pixel for a tiny change of ``yc``. ``inf, -inf`` (empty) where it misses by more.
    """
    lo = np.full(len(yc), np.inf)
    hi = np.full(len(yc), -np.inf)
    flat = np.zeros(len(yc), dtype=bool)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        xa, ya, xb, yb = X[:, a], Y[:, a], X[:, b], Y[:, b]
        dy = yb - ya
        flat |= np.abs(xb - xa) > 1e3 * np.abs(dy)
        crosses = (np.minimum(ya, yb) <= yc) & (yc <= np.maximum(ya, yb)) & (dy != 0)
        x = xa + (yc - ya) * (xb - xa) / np.where(dy != 0, dy, 1.0)
        lo = np.where(crosses, np.minimum(lo, x), lo)
        hi = np.where(crosses, np.maximum(hi, x), hi)
    ymin, ymax = Y.min(axis=1), Y.max(axis=1)
    near = (yc >= ymin - 1e-3) & (yc <= ymax + 1e-3)
    whole = flat | (near & ~((yc >= ymin) & (yc <= ymax)))
    lo[whole], hi[whole] = -np.inf, np.inf
    return lo, hi
