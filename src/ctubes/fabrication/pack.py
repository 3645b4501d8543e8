"""Packing parts onto sheets: first-fit decreasing shelves of oriented bounding boxes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctubes.errors import CTubeError

__all__ = ["pack_rectangles", "Placement"]


@dataclass(frozen=True)
class Placement:
    """Where a rectangle went: lower-left corner ``(x, y)`` on ``sheet``; ``turned`` = rotated 90 degrees."""

    sheet: int
    x: float
    y: float
    turned: bool


def pack_rectangles(sizes, width: float, height: float, gap: float = 0.0, allow_turn: bool = True
                    ) -> list[Placement]:
    """Pack rectangles ``(w, h)`` on as many ``width x height`` sheets as needed.

    Shelves: rectangles sorted by height (tallest first) go on the first shelf, on
    any sheet, with room; a new shelf opens on the first sheet with height left,
    else on a new sheet. ``gap`` separates rectangles from each other (not from the
    area's edge).

    Parameters
    ----------
    sizes : (K, 2) float array
    width, height : float
        Usable area of one sheet.
    gap : float
    allow_turn : bool
        Turn a rectangle by 90 degrees when only that fits, or when it lies flatter that way.

    Returns
    -------
    list of Placement, in the input order

    Examples
    --------
    >>> p = pack_rectangles([[4, 1], [4, 1], [4, 1]], 5, 2.5, gap=0.5)
    >>> [(q.sheet, q.x, q.y) for q in p]
    [(0, 0.0, 0.0), (0, 0.0, 1.5), (1, 0.0, 0.0)]
    """
    S = np.asarray(sizes, dtype=float).reshape(-1, 2)
    dims = []
    for w, h in S:
        fits = w <= width and h <= height
        fits_t = h <= width and w <= height
        if not fits and not (allow_turn and fits_t):
            raise CTubeError(f"pack: a part of {w:.4g} x {h:.4g} does not fit a {width:.4g} x {height:.4g} area")
        turned = allow_turn and fits_t and (not fits or h > w)
        dims.append((h, w, True) if turned else (w, h, False))
    order = sorted(range(len(S)), key=lambda k: -dims[k][1])
    shelves: list[list[float]] = []  # [sheet, y, shelf height, x used]
    used_height: list[float] = []
    out: list[Placement | None] = [None] * len(S)
    for k in order:
        w, h, turned = dims[k]
        spot = None
        for shelf in shelves:
            if h <= shelf[2] + 1e-12 and shelf[3] + (gap if shelf[3] > 0 else 0) + w <= width + 1e-12:
                spot = shelf
                break
        if spot is None:
            for sheet, top in enumerate(used_height):
                y = top + gap if top > 0 else 0.0
                if y + h <= height + 1e-12:
                    spot = [sheet, y, h, 0.0]
                    used_height[sheet] = y + h
                    shelves.append(spot)
                    break
        if spot is None:
            used_height.append(h)
            spot = [len(used_height) - 1, 0.0, h, 0.0]
            shelves.append(spot)
        x = spot[3] + (gap if spot[3] > 0 else 0.0)
        out[k] = Placement(int(spot[0]), float(x), float(spot[1]), bool(turned))
        spot[3] = x + w
    return out  # type: ignore[return-value]
