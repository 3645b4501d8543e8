"""Splitting flat chains into segments that fit a sheet, at quad boundaries."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ctubes.errors import SheetTooSmallError
from ctubes.fabrication.geometry import convex_hull, extents, hull_angles, polygon_area

__all__ = ["fit_angle", "ruling_arclength", "Segment", "SheetTooSmallError", "split_chain"]

#: Extra orientations tried (besides the hull's edge directions) when rotation is free.
_FREE_ANGLES = np.radians(np.arange(0.0, 180.0, 7.5))


@dataclass
class Segment:
    """One part to cut: quads ``[q0, q1)`` of a flat chain, and what is drawn on it.

    Coordinates are in drawing units, in the chain's flat frame; ``angle`` and
    ``offset`` place the part on sheet ``sheet`` (``p_sheet = R(angle) p + offset``).
    """

    id: str
    chain: int
    kind: str
    q0: int
    q1: int
    quad_strip: np.ndarray
    quad_j: np.ndarray
    rulings: np.ndarray  # (n + 1, 2, 2)
    tube: int = 0
    outline: np.ndarray | None = None  # (P, 2) closed cut polygon, counter-clockwise
    body: np.ndarray | None = None  # (P, 2) the strip itself, without tabs or offsets
    holes: list = field(default_factory=list)  # (x, y, radius)
    slits: list = field(default_factory=list)  # (2, 2) open cut lines (zipper slits)
    slit_width: float = 0.0  # slits are cut this wide (material thickness), see tabs.slit_shape
    hole_keys: list = field(default_factory=list)  # (tube, gluing curve, m): equal on the two glued parts
    folds: list = field(default_factory=list)  # ((x0, y0), (x1, y1)) score lines
    fold_kinds: list = field(default_factory=list)  # "mountain" | "valley" of each fold, seen on the drawn face
    engrave: list = field(default_factory=list)  # ((x0, y0), (x1, y1)) engraved lines (ticks)
    labels: list = field(default_factory=list)  # Label
    neighbours: dict = field(default_factory=dict)  # side (0: A, 1: B) -> (n,) array of neighbour ids
    neighbour_sets: dict = field(default_factory=dict)  # side -> (n, D) every part on that curve, -1 padded
    prev: int = -1  # index (into the segments) of the segment before this one along its strip, -1 at a free end
    next: int = -1  # ... and after it; a closed strip's last segment is followed by its first
    fit_angle: float | None = None  # an orientation known to fit the sheet, see fit_angle()
    angle: float = 0.0
    offset: tuple = (0.0, 0.0)
    sheet: int = -1

    @property
    def num_quads(self) -> int:
        return self.q1 - self.q0

    def area(self) -> float:
        return abs(polygon_area(self.outline if self.outline is not None else self.body))

    def chord_angle(self) -> float:
        """Direction from the first ruling's midpoint to the last one's."""
        m = self.rulings.mean(axis=1)
        d = m[-1] - m[0]
        if np.hypot(*d) < 1e-12:
            d = m[len(m) // 2] - m[0]
        return float(np.arctan2(d[1], d[0]))


def fit_angle(points, width: float, height: float, rotation: str = "free", chord_angle: float = 0.0):
    """An orientation that fits ``points`` into a ``width x height`` box, or None.

    Parameters
    ----------
    points : (K, 2) float array
    width, height : float
    rotation : {"free", "grain"}
        ``grain`` only tries ``chord_angle`` (and its 180-degree turn, which has the same extent).
    chord_angle : float
        The strip's own direction, radians.

    Returns
    -------
    float or None
        ``a`` such that ``rotate(points, -a)`` fits (x within width, y within height).

    Examples
    --------
    >>> pts = np.array([[0, 0], [10, 10], [9, 11], [-1, 1]], dtype=float)
    >>> fit_angle(pts, 15, 2) is not None, fit_angle(pts, 12, 12, "grain", 0.0) is not None
    (True, True)
    >>> fit_angle(pts, 10, 2, "grain", 0.0) is None
    True
    """
    hull = convex_hull(points)
    if rotation == "grain":
        candidates = np.array([chord_angle])
    else:
        base = hull_angles(hull)
        candidates = np.concatenate([base, base + np.pi / 2, _FREE_ANGLES])
    w, h = extents(hull, candidates)
    slack = np.minimum(width - w, height - h)
    ok = (w <= width) & (h <= height)
    if not ok.any():
        return None
    return float(candidates[np.argmax(np.where(ok, slack, -np.inf))])


def ruling_arclength(rulings) -> np.ndarray:
    """Cumulative length of the strip's mid-line at each ruling: ``(R,)``."""
    m = np.asarray(rulings).mean(axis=1)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(m, axis=0), axis=1))])


class _Cutter:
    """Where a flat chain may be cut: which quad ranges fit the sheet (:func:`split_chain`)."""

    def __init__(self, R, W: float, H: float, rotation: str, max_length: float, first_partner, area: str):
        self.R, self.W, self.H, self.rotation, self.max_length, self.area = R, W, H, rotation, max_length, area
        self.Q = Q = len(R) - 1
        self.s = ruling_arclength(R)
        self.partner = np.full(Q, Q + 1) if first_partner is None else np.asarray(first_partner)
        self.m = R.mean(axis=1)

    def ok(self, q0: int, q1: int, max_length: float) -> bool:
        """Quads ``q0 .. q1 - 1`` fit as one segment (no longer than ``max_length`` if positive)."""
        s, R, m = self.s, self.R, self.m
        if max_length > 0 and s[q1] - s[q0] > max_length * (1 + 1e-12) and q1 - q0 > 1:
            return False
        if q1 - q0 > 1 and self.partner[q0:q1].min() < q1:
            return False
        pts = R[q0:q1 + 1].reshape(-1, 2)
        d = m[q1] - m[q0]
        return fit_angle(pts, self.W, self.H, self.rotation, float(np.arctan2(d[1], d[0]))) is not None

    def greedy(self, limit: float) -> list[int]:
        """Fewest cuts: each segment as long as fits (bisection), segments at most ``limit`` long."""
        Q, cuts = self.Q, [0]
        while cuts[-1] < Q:
            q0 = cuts[-1]
            if not self.ok(q0, q0 + 1, limit):
                raise SheetTooSmallError(f"sheet: quad {q0} of the strip does not fit on a {self.area}; "
                                         "enlarge the sheet or reduce the scale")
            lo, hi = q0 + 1, Q
            if self.ok(q0, hi, limit):
                lo = hi
            while lo < hi:
                mid = (lo + hi + 1) // 2
                if self.ok(q0, mid, limit):
                    lo = mid
                else:
                    hi = mid - 1
            cuts.append(lo)
        return cuts

    def backward(self, limit: float) -> list[int]:
        """The greedy cuts from the far end: each segment, from the last, as long as fits."""
        cuts = [self.Q]
        while cuts[-1] > 0:
            q1 = cuts[-1]
            lo, hi = 0, q1 - 1  # the smallest q0 with quads q0 .. q1 - 1 fitting
            if self.ok(0, q1, limit):
                hi = 0
            while lo < hi:
                mid = (lo + hi) // 2
                if self.ok(mid, q1, limit):
                    hi = mid
                else:
                    lo = mid + 1
            cuts.append(hi)
        return cuts[::-1]

    def balanced(self, forward: list[int]) -> list[int] | None:
        """Cuts as near equal lengths as fit, when :meth:`even` does not: each cut of the equal split is moved
        into the range between the greedy cuts from the two ends, where the rest of the chain still fits in the
        remaining segments. Without it the greedy split can end in a sliver of one quad that holds no label."""
        back = self.backward(self.max_length)
        n = len(forward) - 1
        if len(back) != n + 1:
            return None
        s = self.s
        even = np.searchsorted(s, s[-1] * np.arange(n + 1) / n)
        cuts = [int(np.clip(e, min(b, f), max(b, f))) for e, b, f in zip(even, back, forward, strict=True)]
        cuts[0], cuts[-1] = 0, self.Q
        if any(b <= a for a, b in zip(cuts[:-1], cuts[1:], strict=True)):
            return None
        if all(self.ok(a, b, self.max_length) for a, b in zip(cuts[:-1], cuts[1:], strict=True)):
            return cuts
        return None

    def even(self, n: int) -> list[int] | None:
        """Cuts into ``n`` segments of equal length, or None if one of them does not fit."""
        s, Q = self.s, self.Q
        c = np.unique(np.clip(np.searchsorted(s, s[-1] * np.arange(n + 1) / n), 0, Q))
        c[0], c[-1] = 0, Q
        if len(c) == n + 1 and all(self.ok(a, b, self.max_length) for a, b in zip(c[:-1], c[1:], strict=True)):
            return [int(v) for v in c]
        return None


def split_chain(rulings, width: float, height: float, *, rotation: str = "free", max_length: float = 0.0,
                first_partner=None, pad: float = 0.0, balance: bool = True, count: int = 0
                ) -> list[tuple[int, int]]:
    """Cut positions along a flat chain so that every segment fits the sheet.

    Parameters
    ----------
    rulings : (Q + 1, 2, 2) float array
        Flat rulings of the chain in drawing units.
    width, height : float
        Usable sheet area.
    rotation : {"free", "grain"}
    max_length : float
        Longest mid-line length of a segment; 0 for no limit.
    first_partner : (Q,) int array, optional
        From :func:`ctubes.fabrication.overlap.first_partner`; segments never hold both quads of an
        overlapping pair.
    pad : float
        Room kept around each segment (tabs, offsets), subtracted from both sheet sizes twice.
    balance : bool
        Once the smallest count is known, move the cuts to even out segment lengths where they still fit.
    count : int
        At least this many segments (equal lengths where they fit).

    Returns
    -------
    list of (q0, q1)
        Quad ranges covering ``0..Q`` in order.

    Examples
    --------
    >>> x = np.linspace(0, 100, 101)
    >>> R = np.stack([np.c_[x, 0 * x], np.c_[x, 0 * x + 5]], axis=1)
    >>> split_chain(R, 30, 10)
    [(0, 25), (25, 50), (50, 75), (75, 100)]
    >>> split_chain(R, 30, 10, count=5)
    [(0, 20), (20, 40), (40, 60), (60, 80), (80, 100)]
    """
    R = np.asarray(rulings, dtype=float)
    Q = len(R) - 1
    W, H = width - 2 * pad, height - 2 * pad
    if W <= 0 or H <= 0:
        raise SheetTooSmallError(f"sheet: usable area {width} x {height} leaves nothing after a pad of {pad}")
    cutter = _Cutter(R, W, H, rotation, max_length, first_partner, f"{width} x {height} area (pad {pad})")
    s = cutter.s
    cuts = cutter.greedy(max_length)
    n = len(cuts) - 1
    if count > n and Q >= count:
        cuts = cutter.even(count) or cutter.greedy(min(max_length, s[-1] / count) if max_length > 0 else s[-1] / count)
        n = len(cuts) - 1
    if balance and n > 1:
        cuts = cutter.even(n) or cutter.balanced(cuts) or cuts
    return [(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
