"""Readable labels on the parts: segment ids, neighbour ids along glued edges and index ticks.

Text boxes are modelled as ``CHAR_WIDTH * height`` per character by ``height``: a
conservative box for a monospace font at that em size (SVG ``font-size``, the PDF's
font size, DXF text scaled to it). A label is kept only if its whole box lies
inside the part's strip, crosses no cut and keeps clear of stitching holes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ctubes.fabrication.geometry import box_corners, box_inside, boxes_inside
from ctubes.tolerances import TINY

__all__ = [
    "boxes_overlap", "chain_name", "CHAR_WIDTH", "direction", "directions", "Label", "LabelPlacer",
    "rectangles_overlap", "SHRINK", "side_frame",
]

#: Advance of one character over the text height (monospace fonts are about 0.6).
CHAR_WIDTH = 0.7
#: Each retry shrinks a label by this factor until it fits or reaches the smallest height.
SHRINK = 0.8


@dataclass(frozen=True)
class Label:
    """Engraved text, centred at ``(x, y)``, baseline along ``angle`` (radians)."""

    text: str
    x: float
    y: float
    angle: float
    height: float
    kind: str = "id"  # id | neighbour | index

    def box(self) -> np.ndarray:
        """(4, 2) corners of the text's box."""
        return box_corners((self.x, self.y), self.angle, CHAR_WIDTH * self.height * len(self.text), self.height)


def chain_name(k: int) -> str:
    """Letters for chain ``k``: A ... Z, AA, AB ...

    >>> [chain_name(k) for k in (0, 25, 26, 27)]
    ['A', 'Z', 'AA', 'AB']
    """
    name = ""
    k += 1
    while k > 0:
        k, r = divmod(k - 1, 26)
        name = chr(65 + r) + name
    return name


def _window(rulings, s, r: int, half: float):
    """Polygon of the rulings around ruling ``r`` reaching ``half`` along the mid-line each way."""
    n = len(rulings) - 1
    lo = int(np.searchsorted(s, s[r] - half, side="right")) - 1
    hi = int(np.searchsorted(s, s[r] + half, side="left"))
    lo, hi = max(lo, 0), min(hi, n)
    if hi <= lo:
        hi = min(lo + 1, n)
        lo = max(hi - 1, 0)
    A, B = rulings[lo:hi + 1, 0], rulings[lo:hi + 1, 1]
    return np.concatenate([B, A[::-1]])


def _clear_of_holes(corners, holes, clearance: float) -> bool:
    if not len(holes):
        return True
    c = corners.mean(axis=0)
    u = corners[1] - corners[0]
    v = corners[3] - corners[0]
    hw, hh = 0.5 * np.hypot(*u), 0.5 * np.hypot(*v)
    u, v = u / max(2 * hw, TINY), v / max(2 * hh, TINY)
    h = np.asarray(holes)
    d = h[:, :2] - c
    du = np.clip(np.abs(d @ u) - hw, 0, None)
    dv = np.clip(np.abs(d @ v) - hh, 0, None)
    return bool(np.all(np.hypot(du, dv) > h[:, 2] + clearance))


class LabelPlacer:
    """Fits labels into one segment.

    Parameters
    ----------
    rulings : (n + 1, 2, 2) float array
        The segment's flat rulings.
    holes : (H, 3) float array
        Stitching holes ``(x, y, radius)``; labels keep clear of them.
    max_height, min_height : float
    cuts : sequence of (2, 2) float arrays
        Cut segments inside the part (zipper slits) that labels must not touch.
    """

    def __init__(self, rulings, holes, max_height: float, min_height: float, cuts=()):
        self.R = np.asarray(rulings, dtype=float)
        c = np.asarray(cuts, dtype=float).reshape(-1, 2, 2)
        self.cuts = (c[:, 0], c[:, 1])
        m = 0.5 * (self.R[:, 0] + self.R[:, 1])
        self.s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(m, axis=0), axis=1))])
        self.holes = np.asarray(holes, dtype=float).reshape(-1, 3)
        self.max_height, self.min_height = max_height, min_height
        self.placed: list[Label] = []
        self._boxes: list[np.ndarray] = []
        self.skipped = 0

    def cut_lines(self) -> list:
        """The cuts labels keep off, as ``(2, 2)`` segments."""
        return [np.array([a, b]) for a, b in zip(*self.cuts, strict=True)]

    def fits(self, label: Label, r: int, corners=None) -> bool:
        corners = label.box() if corners is None else corners
        half = 0.5 * np.hypot(CHAR_WIDTH * label.height * len(label.text), label.height) + label.height
        poly = _window(self.R, self.s, r, half)
        return box_inside(corners, poly, self.cuts) and _clear_of_holes(corners, self.holes, 0.25 * label.height)

    def place(self, text: str, r: int, where, angle: float, kind: str, max_height: float | None = None,
              tries=(0,)) -> Label | None:
        """Place ``text`` near ruling ``r``, at ``where(r, height) -> (x, y)``, largest height that fits.

        ``tries`` are ruling offsets from ``r`` to try in turn.
        """
        h = self.max_height if max_height is None else max_height
        n = len(self.R) - 1
        while h >= self.min_height * (1 - 1e-9):
            for dr in tries:
                rr = r + dr
                if not 0 <= rr <= n:
                    continue
                x, y = where(rr, h)
                lab = Label(text, float(x), float(y), float(angle if not callable(angle) else angle(rr)), h, kind)
                box = lab.box()
                if not self._collides(box) and self.fits(lab, rr, box):
                    self.placed.append(lab)
                    self._boxes.append(box)
                    return lab
            h *= SHRINK
        self.skipped += 1
        return None

    def place_batch(self, items, height: float, kind: str) -> list[bool]:
        """Place many labels of one ``height`` at once; returns which were placed.

        ``items`` are ``(text, x, y, angle)``. The tests are those of :meth:`fits`, vectorized
        over the batch against the whole strip body; a label that fails is left for
        :meth:`place` to retry smaller.
        """
        if not items:
            return []
        texts = [t for t, *_ in items]
        xy = np.array([(x, y) for _, x, y, _ in items], dtype=float)
        ang = np.array([a for *_, a in items], dtype=float)
        width = CHAR_WIDTH * height * np.array([len(t) for t in texts], dtype=float)
        u = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        v = np.stack([-u[:, 1], u[:, 0]], axis=1)
        hw, hh = 0.5 * width[:, None], 0.5 * height
        corners = np.stack([xy - hw * u - hh * v, xy + hw * u - hh * v, xy + hw * u + hh * v, xy - hw * u + hh * v],
                           axis=1)
        ok = boxes_inside(corners, np.concatenate([self.R[:, 1], self.R[::-1, 0]]), self.cuts)
        if len(self.holes):
            du = np.abs(np.einsum("thk,tk->th", self.holes[None, :, :2] - xy[:, None], u)) - hw
            dv = np.abs(np.einsum("thk,tk->th", self.holes[None, :, :2] - xy[:, None], v)) - hh
            dist = np.hypot(np.clip(du, 0, None), np.clip(dv, 0, None))
            ok &= np.all(dist > self.holes[None, :, 2] + 0.25 * height, axis=1)
        # Collisions with the boxes placed before and among the batch, all at once; then the same
        # sequential rule as _collides (each against every box placed before it).
        prev = list(self._boxes)  # a copy: the loop below appends to self._boxes
        pool = np.concatenate([np.asarray(prev).reshape(-1, 4, 2), corners])
        cand = np.flatnonzero(ok)
        meets = boxes_overlap(corners[cand], pool) if len(cand) else np.zeros((0, len(pool)), bool)
        order = list(range(len(prev)))  # pool indices of the placed boxes, in placement order
        placed = [False] * len(items)
        for row, k in enumerate(cand):
            if not meets[row, order].any():
                text, x, y, angle = items[k]
                self.placed.append(Label(text, float(x), float(y), float(angle), height, kind))
                self._boxes.append(corners[k])
                order.append(len(prev) + k)
                placed[k] = True
        return placed

    def _collides(self, b) -> bool:
        """Whether box ``b (4, 2)`` meets any box placed so far.

        Circumscribed circles of all placed boxes first (one vectorized test), then separating
        axes in plain floats for the few that are close (same tests as :func:`boxes_overlap`).
        """
        if not self._boxes:
            return False
        placed = np.asarray(self._boxes, dtype=float)
        centres = 0.5 * (placed[:, 0] + placed[:, 2])
        radii = 0.5 * np.hypot(*(placed[:, 2] - placed[:, 0]).T)
        b = np.asarray(b, dtype=float)
        c, r = 0.5 * (b[0] + b[2]), 0.5 * math.hypot(*(b[2] - b[0]))
        close = np.flatnonzero(np.hypot(*(centres - c).T) <= r + radii)
        bl = b.tolist()
        return any(_sat_overlap(bl, placed[k].tolist()) for k in close)


def _sat_overlap(a, b) -> bool:
    """:func:`rectangles_overlap` on corner lists ``[[x, y]] * 4`` in plain floats."""
    for r in (a, b):
        for k in (1, 3):
            ex, ey = r[k][0] - r[0][0], r[k][1] - r[0][1]
            pa = [x * ex + y * ey for x, y in a]
            pb = [x * ex + y * ey for x, y in b]
            if max(pa) <= min(pb) or max(pb) <= min(pa):
                return False
    return True


def boxes_overlap(a, b) -> np.ndarray:
    """Pairwise :func:`rectangles_overlap` of ``a (K, 4, 2)`` and ``b (L, 4, 2)``: ``(K, L)`` bool.

    Boxes whose circumscribed circles are apart are not compared further.

    >>> sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    >>> boxes_overlap(np.stack([sq, sq + 3]), np.stack([sq + 0.5, sq + 1.5])).tolist()
    [[True, False], [False, False]]
    """
    a = np.asarray(a, dtype=float).reshape(-1, 4, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 4, 2)
    ca, cb = 0.5 * (a[:, 0] + a[:, 2]), 0.5 * (b[:, 0] + b[:, 2])
    ra = 0.5 * np.hypot(*(a[:, 2] - a[:, 0]).T)
    rb = 0.5 * np.hypot(*(b[:, 2] - b[:, 0]).T)
    d = ca[:, None] - cb[None]
    out = np.hypot(d[..., 0], d[..., 1]) <= ra[:, None] + rb[None]
    # separating axes: the two edge directions of each box, as in rectangles_overlap
    for r, own in ((a, 0), (b, 1)):
        for e in (r[:, 1] - r[:, 0], r[:, 3] - r[:, 0]):
            E = e[:, None, None, :] if own == 0 else e[None, :, None, :]
            pa = a[:, None, :, 0] * E[..., 0] + a[:, None, :, 1] * E[..., 1]  # (K, L, 4)
            pb = b[None, :, :, 0] * E[..., 0] + b[None, :, :, 1] * E[..., 1]
            out &= ~((pa.max(axis=-1) <= pb.min(axis=-1)) | (pb.max(axis=-1) <= pa.min(axis=-1)))
    return out


def rectangles_overlap(a, b) -> bool:
    """Whether two rectangles ``(4, 2)`` (corners in order) overlap, by separating axes.

    >>> sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    >>> rectangles_overlap(sq, sq + 0.5), rectangles_overlap(sq, sq + 1.5)
    (True, False)
    """
    for r in (a, b):
        for e in (r[1] - r[0], r[3] - r[0]):
            pa, pb = a @ e, b @ e
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True


def directions(rulings) -> np.ndarray:
    """Angle of the mid-line at every ruling, ``(n + 1,)`` (central differences)."""
    m = 0.5 * (rulings[:, 0] + rulings[:, 1])
    idx = np.arange(len(m))
    d = m[np.minimum(idx + 1, len(m) - 1)] - m[np.maximum(idx - 1, 0)]
    return np.arctan2(d[:, 1], d[:, 0])


def direction(rulings, r: int) -> float:
    """Angle of the mid-line at ruling ``r``."""
    m = rulings.mean(axis=1)
    a, b = max(r - 1, 0), min(r + 1, len(m) - 1)
    d = m[b] - m[a]
    return float(np.arctan2(d[1], d[0]))


def side_frame(rulings, r: int, side: int):
    """Point on ``side`` at ruling ``r``, unit vector into the part along the ruling, ruling length."""
    p = rulings[r, side]
    q = rulings[r, 1 - side]
    d = q - p
    L = float(np.hypot(*d))
    return p, d / max(L, TINY), L
