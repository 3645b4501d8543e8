"""Nesting parts on sheets: irregular nesting with sparrow, or bottom-left placement of raster masks.

:func:`nest` tries the raster packer below and, when that needs more sheets than the parts' area
proves necessary and spyrrow is installed, the sparrow heuristic (:mod:`ctubes.fabrication.sparrow`),
keeping whichever needs fewer sheets; the result is cached (:mod:`ctubes.fabrication.nestcache`).
The raster packer is the fallback where spyrrow is missing and the first guess elsewhere:

Each part, in each allowed orientation, is rasterized onto a grid of cells and
grown by half the part spacing (plus a cell, for safety); two parts whose grown
masks share no cell are at least ``gap`` apart, so parts never overlap. Where a
mask fits on a sheet follows for every position at once from one correlation
(FFT) with the sheet's occupancy. Curved strips nest into each other's bends,
which bounding boxes cannot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctubes.errors import CTubeError
from ctubes.fabrication.drawing import transform
from ctubes.fabrication.geometry import min_area_angle, polygon_area
from ctubes.fabrication.nestcache import cached, nesting_key
from ctubes.fabrication.sparrow import available, sparrow_nest

__all__ = ["default_cell", "ENGINES", "grow_cells", "nest", "part_mask", "Placed", "raster_nest", "uses_sparrow"]

#: Nesting engines: ``auto`` (sparrow where it saves a sheet, else raster), ``sparrow`` or ``raster``.
ENGINES = ("auto", "sparrow", "raster")


@dataclass(frozen=True)
class Placed:
    """A part on ``sheet``: sheet point = ``R(angle) p + offset`` (usable-area coordinates)."""

    sheet: int
    angle: float
    offset: tuple


def part_mask(outline, angle: float, cell: float, grow: int):
    """Cells covered by ``outline`` rotated by ``angle``, grown by ``grow`` cells.

    Returns
    -------
    mask : (kx, ky) bool array
    lo : (2,) float array
        Position of the mask's corner in the rotated part's coordinates.
    """
    from matplotlib.path import Path  # the raster packer's imports (0.5 s) wait until it runs: a cached nesting
    from scipy.ndimage import binary_dilation  # needs none of them

    P = transform(outline, angle, (0.0, 0.0))
    lo = P.min(axis=0) - grow * cell
    hi = P.max(axis=0) + grow * cell
    shape = np.maximum(np.ceil((hi - lo) / cell).astype(int), 1)
    xs = lo[0] + (np.arange(shape[0]) + 0.5) * cell
    ys = lo[1] + (np.arange(shape[1]) + 0.5) * cell
    cx, cy = np.meshgrid(xs, ys, indexing="ij")
    inside = Path(P).contains_points(np.c_[cx.ravel(), cy.ravel()]).reshape(shape)
    # Thin parts may pass between cell centres: mark the cells of points sampled along the boundary too.
    seg = np.roll(P, -1, axis=0) - P
    steps = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) / (0.5 * cell)).astype(int), 1)
    t = np.concatenate([np.arange(k) / k for k in steps])
    base = np.repeat(P, steps, axis=0) + t[:, None] * np.repeat(seg, steps, axis=0)
    idx = np.clip(((base - lo) / cell).astype(int), 0, shape - 1)
    inside[idx[:, 0], idx[:, 1]] = True
    if grow > 0:
        inside = binary_dilation(inside, structure=np.ones((3, 3), bool), iterations=grow)
    return inside, lo


def default_cell(width: float, height: float) -> float:
    """Grid cell of :func:`nest` for a usable area."""
    return min(width, height) / 120.0


def grow_cells(gap: float, cell: float) -> int:
    """Cells a mask grows by so that disjoint masks keep ``gap`` apart."""
    return int(np.ceil(0.5 * gap / cell)) + 1


def uses_sparrow(engine: str) -> bool:
    """Whether :func:`nest` with ``engine`` may run sparrow: spyrrow is installed and the engine is not ``raster``."""
    return engine != "raster" and available()


def nest(outlines, width: float, height: float, gap: float, rotation: str = "free", chord_angles=None,
         fit_angles=None, engine: str = "auto", time_limit: float = 10.0, seed: int = 0) -> list[Placed]:
    """Place every outline on sheets of ``width x height``: the fewest sheets of the engines tried.

    A nesting is kept in the user's cache (:mod:`ctubes.fabrication.nestcache`): the same parts on the
    same sheets with the same settings are read back, not nested again.

    Parameters
    ----------
    outlines, width, height, gap, rotation, chord_angles, fit_angles
        As for :func:`raster_nest`.
    engine : {"auto", "sparrow", "raster"}
        ``auto`` runs sparrow only when the raster packer needs more sheets than the parts' area
        proves necessary, and keeps it only when it needs fewer; ``sparrow`` prefers it whenever it
        succeeds. Without spyrrow both fall back to the raster packer.
    time_limit : float
        Seconds for sparrow, all sheets together.
    seed : int
        sparrow's random seed: the same seed gives the same placements (unless the time limit is hit).

    Returns
    -------
    list of Placed, in the input order

    Examples
    --------
    >>> sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
    >>> out = nest([sq, sq], 25, 12, gap=1, engine="raster")
    >>> [p.sheet for p in out]
    [0, 0]
    """
    if engine not in ENGINES:
        raise CTubeError(f"nest: engine {engine!r}: expected one of {list(ENGINES)}")
    solver = f"{sparrow_nest.__module__}.{sparrow_nest.__qualname__}" if available() else None
    key = nesting_key(outlines, width, height, gap, rotation, chord_angles, fit_angles, engine, time_limit, seed,
                      solver=solver)
    rows = cached(key, len(outlines), lambda: [(p.sheet, p.angle, p.offset) for p in _nest(
        outlines, width, height, gap, rotation, chord_angles, fit_angles, engine, time_limit, seed)])
    return [Placed(s, a, o) for s, a, o in rows]


def _nest(outlines, width, height, gap, rotation, chord_angles, fit_angles, engine, time_limit, seed):
    """:func:`nest` without the cache."""
    raster = raster_nest(outlines, width, height, gap, rotation, chord_angles, fit_angles) if engine != "sparrow" \
        else None

    def fallback():  # the raster packer's layout, computed once
        return raster if raster is not None else raster_nest(outlines, width, height, gap, rotation, chord_angles,
                                                             fit_angles)

    sheets = None if raster is None else 1 + max((p.sheet for p in raster), default=-1)
    # No packing uses fewer sheets than the parts' area fills: where the raster packer reaches that, it stays.
    least = int(np.ceil(sum(abs(polygon_area(P)) for P in outlines) / (width * height) - 1e-9))
    if engine == "raster" or not available() or not len(outlines) or (sheets is not None and sheets <= max(least, 1)):
        return fallback()
    if rotation == "grain":
        a0 = [0.0] * len(outlines) if chord_angles is None else [float(a) for a in chord_angles]
        orientations = [[-a, -a + np.pi] for a in a0]
    else:
        orientations = [None] * len(outlines)

    def one_sheet(keys):  # the raster packer on the parts sparrow has left, if it needs a single sheet for them
        sub = raster_nest([outlines[k] for k in keys], width, height, gap, rotation,
                          None if chord_angles is None else [chord_angles[k] for k in keys],
                          None if fit_angles is None else [fit_angles[k] for k in keys])
        return None if any(p.sheet for p in sub) else [(p.angle, p.offset) for p in sub]

    found = sparrow_nest(outlines, width, height, gap, orientations, time_limit, seed,
                         max_sheets=None if sheets is None else sheets - 1, last_sheet=one_sheet)
    if found is None:
        return fallback()
    return [Placed(s, a, o) for s, a, o in found]


def raster_nest(outlines, width: float, height: float, gap: float, rotation: str = "free", chord_angles=None,
                fit_angles=None, cell: float | None = None, lookback: int = 4) -> list[Placed]:
    """Place every outline on sheets of ``width x height``, largest parts first, bottom-left.

    Parameters
    ----------
    outlines : list of (P, 2) float arrays
    width, height : float
        Usable area of a sheet.
    gap : float
        Smallest distance between two parts.
    rotation : {"free", "grain"}
        ``free`` tries the part's smallest-rectangle orientation and its half turn (plus
        ``fit_angles``); ``grain`` only its chord direction (``chord_angles``) and its reverse.
    chord_angles : list of float, optional
    fit_angles : list of float or None, optional
        Per part, an angle ``a`` known to fit (``rotate(P, -a)`` within the area), tried as well (free rotation).
    cell : float, optional
        Grid cell size; default :func:`default_cell`.
    lookback : int
        Only the last ``lookback`` sheets are tried before opening a new one (keeps the cost linear).

    Returns
    -------
    list of Placed, in the input order

    Examples
    --------
    >>> sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
    >>> out = raster_nest([sq, sq, sq], 25, 12, gap=1)
    >>> [p.sheet for p in out]
    [0, 0, 1]
    """
    from scipy.fft import next_fast_len

    c = default_cell(width, height) if cell is None else float(cell)
    grow = grow_cells(gap, c)
    gx, gy = int(np.floor(width / c)), int(np.floor(height / c))
    # Circular correlation of this size leaves every fully-inside position free of wrap-around.
    shape = (next_fast_len(gx, real=True), next_fast_len(gy, real=True))
    sheets: list[np.ndarray] = []
    spectra: list[np.ndarray] = []
    order = sorted(range(len(outlines)), key=lambda k: -abs(polygon_area(outlines[k])))
    out: list[Placed | None] = [None] * len(outlines)
    for k in order:
        P = np.asarray(outlines[k], dtype=float)
        candidates, fallback = _orientations(P, k, rotation, chord_angles, fit_angles)
        masks = _masks(P, candidates, c, grow, gx, gy, shape)
        if not masks and rotation != "grain":
            masks = _masks(P, fallback, c, grow, gx, gy, shape)
        if not masks:
            raise CTubeError(f"nest: part {k} does not fit a {width:.4g} x {height:.4g} area in any allowed "
                             "orientation")
        out[k] = _place(masks, sheets, spectra, lookback, gx, gy, shape, c)
    return out  # type: ignore[return-value]


def _orientations(P, k: int, rotation: str, chord_angles, fit_angles) -> tuple[list, list]:
    """Angles to try for part ``k`` first, and the fallback ones if none of those fits (free rotation only)."""
    fallback = []
    if rotation == "grain":
        a0 = 0.0 if chord_angles is None else float(chord_angles[k])
        candidates = [-a0, -a0 + np.pi]
    else:
        a0 = min_area_angle(P)
        # Long side along the sheet's x first; quarter turns and the known fit only when needed.
        candidates = [-a0, -a0 + np.pi]
        fallback = [-a0 + np.pi / 2, -a0 - np.pi / 2]
        if fit_angles is not None and fit_angles[k] is not None:
            fallback += [-fit_angles[k], -fit_angles[k] + np.pi]
    return candidates, fallback


def _place(masks, sheets: list, spectra: list, lookback: int, gx: int, gy: int, shape, c: float) -> Placed | None:
    """Put one part (its rasterized orientations ``masks``) bottom-left on the first of the last ``lookback``
    sheets where it fits, opening a new sheet if none has room; updates ``sheets`` and their ``spectra``."""
    from scipy.fft import irfft2, rfft2

    first = max(len(sheets) - lookback, 0)
    for s in range(first, len(sheets) + 1):
        if s == len(sheets):
            sheets.append(np.zeros((gx, gy), dtype=np.float64))
            spectra.append(None)
        G = sheets[s]
        free = G.size - float(G.sum())
        best = None
        for ang, m, lo, F, area in masks:
            if area > free:
                continue
            if spectra[s] is None:
                hits = np.zeros((gx - m.shape[0] + 1, gy - m.shape[1] + 1))
            else:
                full = irfft2(spectra[s] * F, shape)
                hits = full[m.shape[0] - 1:gx, m.shape[1] - 1:gy]
            ok = np.argwhere(hits < 0.5)
            if not len(ok):
                continue
            # Bottom-left: lowest top edge first, then leftmost.
            score = (ok[:, 1] + m.shape[1]) * (gx + 1) + ok[:, 0]
            i = int(np.argmin(score))
            if best is None or score[i] < best[0]:
                best = (score[i], ok[i], ang, m, lo)
        if best is not None:
            _, (ix, iy), ang, m, lo = best
            G[ix:ix + m.shape[0], iy:iy + m.shape[1]] += m
            spectra[s] = rfft2(G, shape)
            return Placed(s, float(ang), (float(ix * c - lo[0]), float(iy * c - lo[1])))
    return None  # not reached: an empty sheet holds any mask that fits the area


def _masks(P, angles, c, grow, gx, gy, shape):
    from scipy.fft import rfft2

    out = []
    for ang in angles:
        m, lo = part_mask(P, ang, c, grow)
        if m.shape[0] <= gx and m.shape[1] <= gy:
            # Correlation with the sheet = convolution with the flipped mask.
            out.append((ang, m, lo, rfft2(m[::-1, ::-1].astype(np.float64), shape), float(m.sum())))
    return out

