"""Irregular nesting through ``spyrrow`` (MIT; Python bindings of the sparrow strip-packing heuristic).

sparrow packs parts into one strip of fixed height and shortest length. Sheets come out of it one
at a time: the parts of the remaining set are strip-packed at the usable height, the window of the
usable width that holds the most part area becomes a sheet (a subset of a valid packing is a valid
packing; a window that leaves the other parts within one window is preferred, since they are a sheet
as they lie), and the parts left outside it are packed again (first by a cheaper packer, when the
caller gives one and it needs a single sheet for them), until the strip itself fits a sheet.

Every placement is checked afterwards with shapely (inside the area, ``gap`` from every other part
on its sheet); a placement that fails the check is not returned. The solver runs on one thread with
a fixed seed and an evaluation budget, so a run is repeatable as long as the time limit is not hit.
"""

from __future__ import annotations

import time

import numpy as np
import shapely

from ctubes.fabrication.drawing import transform

__all__ = ["available", "sparrow_nest"]

try:  # an optional accelerator: without it the raster packer of ctubes.fabrication.nest is used
    import spyrrow
except ImportError:  # pragma: no cover - depends on the installation
    spyrrow = None

#: Candidate placements evaluated per part and solver call: enough for the lamp and the Fig. 21
#: network to converge, small enough that a call takes about a second.
EVALUATIONS_PER_PART = 4000


def available() -> bool:
    """Whether spyrrow is importable."""
    return spyrrow is not None


#: Outlines are grown by this fraction of their size and simplified as much before they go to the solver:
#: it computes in single precision and refuses a polygon whose edges come closer than that (long thin
#: strips with hundreds of nearly collinear edges do), and a slightly larger shape is still a safe one.
SHAPE_GROWTH = 1e-4


def _shape(P) -> np.ndarray:
    """A simple polygon for the solver that contains the outline (its convex hull when nothing simpler works)."""
    g = shapely.Polygon(P)
    if not g.is_valid:
        g = shapely.make_valid(g)
        if g.geom_type != "Polygon":
            g = g.convex_hull
    size = float(np.ptp(np.asarray(P, dtype=float), axis=0).max())
    grown = g.buffer(SHAPE_GROWTH * size, join_style="mitre").simplify(SHAPE_GROWTH * size / 4)
    if grown.geom_type == "Polygon" and grown.is_valid and grown.contains(g):
        g = grown
    return np.asarray(shapely.get_coordinates(g.exterior))[:-1]


def _solve(shapes, keys, height, gap, orientations, seconds: int, seed: int):
    """One strip packing of ``shapes[keys]``: ``{key: (angle_rad, (tx, ty))}``, or None if the solver refuses."""
    items = [spyrrow.Item(str(k), [tuple(p) for p in shapes[k].tolist()], demand=1,
                          allowed_orientations=orientations[k]) for k in keys]
    instance = spyrrow.StripPackingInstance("ctubes", strip_height=float(height), items=items)
    config = spyrrow.StripPackingConfig(total_computation_time=max(int(seconds), 1), seed=int(seed), num_workers=1,
                                        min_items_separation=float(gap) if gap > 0 else None,
                                        max_evaluations=EVALUATIONS_PER_PART * len(keys))
    try:
        solution = instance.solve(config)
    except (ValueError, RuntimeError):  # an outline it cannot take, or cannot place: the raster packer takes over
        return None
    return {int(p.id): (np.radians(p.rotation), tuple(p.translation)) for p in solution.placed_items}


def _best_window(polys: dict, width: float, eps: float):
    """Where the next sheet is cut from a strip: its left end ``x0`` and the keys of the parts in it.

    The strip is ``[eps, length + eps]``; a sheet is ``[x0, x0 + width]`` with ``eps`` of room at both
    ends. A strip that fits is one sheet. Otherwise the window holding the most part area, preferring
    one that leaves the other parts within a single window (then the strip gives two sheets and the
    solver is not run again).
    """
    bounds = {k: g.bounds for k, g in polys.items()}
    if max(b[2] for b in bounds.values()) <= width - eps:
        return 0.0, list(polys)
    best = (False, -1.0, 0.0, [])
    for left in sorted({b[0] for b in bounds.values()}):
        inside = [k for k, b in bounds.items() if b[0] >= left - 1e-9 and b[2] <= left + width - 2 * eps + 1e-9]
        rest = [bounds[k] for k in bounds if k not in set(inside)]
        closing = not rest or max(b[2] for b in rest) - min(b[0] for b in rest) <= width - 2 * eps
        score = (closing, sum(polys[k].area for k in inside), left - eps, inside)
        if score[:2] > best[:2]:
            best = score
    return best[2], best[3]


def _one_window(placed: dict, shapes, width: float, eps: float):
    """``placed`` moved along x to start at ``eps`` if its parts span at most ``width - 2 eps``, else None."""
    lo, hi = np.inf, -np.inf
    for k, (a, t) in placed.items():
        x = transform(shapes[k], a, t)[:, 0]
        lo, hi = min(lo, float(x.min())), max(hi, float(x.max()))
    if hi - lo > width - 2 * eps:
        return None
    return {k: (a, (tx - lo + eps, ty)) for k, (a, (tx, ty)) in placed.items()}


def _valid(polys: list, width: float, height: float, gap: float) -> bool:
    """Parts inside ``[0, width] x [0, height]`` and at least ``gap`` apart."""
    box = shapely.box(0.0, 0.0, width, height)
    if not all(box.contains(g) for g in polys):
        return False
    for a in range(len(polys)):
        rest = polys[a + 1:]
        if rest and np.min(shapely.distance(polys[a], rest)) < gap:
            return False
    return True


def _snap(angle: float, allowed) -> float:
    """The allowed rotation nearest the solver's ``angle`` (it reports angles in single precision)."""
    if allowed is None:
        return angle
    d = [abs((angle - a + np.pi) % (2 * np.pi) - np.pi) for a in allowed]
    return float(allowed[int(np.argmin(d))])


def sparrow_nest(outlines, width: float, height: float, gap: float, orientations, time_limit: float = 10.0,
                 seed: int = 0, max_sheets: int | None = None, last_sheet=None):
    """Sheets of ``width x height`` for ``outlines``, or None when spyrrow is missing or gives up.

    Parameters
    ----------
    outlines : list of (P, 2) float arrays
    width, height : float
        Usable area of a sheet.
    gap : float
        Smallest distance between two parts.
    orientations : list of (list of float radians) or None
        Per part, the allowed rotations; None = any angle.
    time_limit : float
        Seconds for all solver calls together.
    seed : int
    max_sheets : int, optional
        Give up (return None) once this many sheets would be needed.
    last_sheet : callable, optional
        ``last_sheet(keys)``: a cheaper packer's placements ``[(angle, (ox, oy)), ...]`` of the parts
        ``keys`` on one sheet, or None when it needs more. Tried on the parts left after a sheet, before
        the solver is run on them again.

    Returns
    -------
    list of (sheet, angle, (ox, oy)) in the input order, or None
        Sheet point = ``R(angle) p + (ox, oy)``.
    """
    if spyrrow is None:
        return None
    outlines = [np.asarray(P, dtype=float) for P in outlines]
    centres = [P.mean(axis=0) for P in outlines]
    # The solver works best near the origin; parts are moved there and moved back in the offsets.
    shapes = [_shape(np.asarray(P, dtype=float) - c) for P, c in zip(outlines, centres, strict=True)]
    degs = [None if o is None else [float(np.degrees(a)) % 360.0 for a in o] for o in orientations]
    # The solver computes in single precision: a sliver of room at the edges and between parts keeps
    # its placements inside the area and ``gap`` apart in double precision.
    eps = 1e-4 * max(width, height)
    out: list = [None] * len(outlines)
    remaining, sheet, spent, placed = list(range(len(outlines))), 0, 0.0, None
    while remaining:
        if max_sheets is not None and sheet >= max_sheets:
            return None
        # What the last strip left is a sheet as it lies if it spans one window; else the cheaper packer may
        # put it on one sheet; else the solver packs it again.
        placed = None if placed is None else _one_window({k: placed[k] for k in remaining}, shapes, width, eps)
        if placed is None and sheet > 0 and last_sheet is not None:
            found = last_sheet(remaining)
            if found is not None:
                for k, (a, o) in zip(remaining, found, strict=True):
                    out[k] = (sheet, float(a), (float(o[0]), float(o[1])))
                return out
        if placed is None:
            seconds = max(time_limit - spent, 1.0)  # past the limit, each further sheet gets a second
            t0 = time.perf_counter()
            # The solver keeps parts the separation away from the strip's edges too, where the sheet's margin
            # already is: the strip is that much higher, and its placements move back by it.
            placed = _solve(shapes, remaining, height - 2 * eps + 2 * (gap + eps), gap + eps, degs,
                            int(np.ceil(seconds)), seed + sheet)
            spent += time.perf_counter() - t0
            if placed is None or set(placed) != set(remaining):
                return None
            placed = {k: (_snap(a, orientations[k]), (tx - gap, ty - gap)) for k, (a, (tx, ty)) in placed.items()}
        polys = {k: shapely.Polygon(transform(shapes[k], a, t)) for k, (a, t) in placed.items()}
        x0, keys = _best_window(polys, width, eps)
        if not keys:
            return None
        moved = [shapely.Polygon(transform(outlines[k] - centres[k], placed[k][0],
                                           (placed[k][1][0] - x0, placed[k][1][1]))) for k in keys]
        if not _valid(moved, width, height, gap):
            return None
        for k in keys:
            a, (tx, ty) = placed[k]
            off = np.array([tx - x0, ty]) - transform(centres[k], a, (0.0, 0.0))
            out[k] = (sheet, float(a), (float(off[0]), float(off[1])))
        remaining = [k for k in remaining if k not in set(keys)]
        sheet += 1
    return out
