"""The part builder: outlines, tabs, zipper slits, stitching holes, fold lines and labels of every segment.

:func:`ctubes.fabrication.layout.fabricate` unrolls and splits the strips into segments; this module turns
each segment into a part to cut (it fills the segment's ``outline``, ``body``, ``folds``, ``holes``,
``slits`` and ``labels``), from the strips' gluing topology (:mod:`ctubes.fabrication.topology`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.path import Path as MplPath

from ctubes.fabrication.geometry import offset_polygon, points_in_polygon, polygon_area, segments_cross
from ctubes.fabrication.labels import SHRINK, LabelPlacer, directions, side_frame
from ctubes.fabrication.options import FabricationOptions
from ctubes.fabrication.segments import Segment
from ctubes.fabrication.tabs import (
    body_edges,
    hole_positions,
    role_carriers,
    runs,
    tab_path_is_clear,
    tab_polygon,
    zipper_slit,
    zipper_tab,
)
from ctubes.fabrication.topology import curve_degrees, other_strips, side_curves, tab_first
from ctubes.tolerances import TINY

__all__ = ["build_parts", "runs_by_key", "runs_by_rows"]


def build_parts(segments, tube, options: FabricationOptions, scale: float, tube_index: int = 0) -> tuple[int, int]:
    """Outlines, tabs, holes, fold lines and labels of the segments of tube ``tube_index``.

    Returns
    -------
    (labels placed, labels skipped)
    """
    ctx = _TubeSides.of(segments, tube, scale, tube_index)
    placed = skipped = 0
    for seg in segments:
        if seg.tube != tube_index:
            continue
        R = seg.rulings
        A, B = R[:, 0], R[:, 1]
        is_strip = seg.kind == "strip"
        glued = _find_neighbours(seg, ctx) if is_strip else {}
        body = np.concatenate([B, A[::-1]])
        seg.body = body if polygon_area(body) > 0 else body[::-1].copy()
        inward = {0: B - A, 1: A - B}
        for side in (0, 1):
            inward[side] = inward[side] / np.maximum(np.linalg.norm(inward[side], axis=1, keepdims=True), TINY)
        tabs = {0: [], 1: []}
        seg.slits = []
        if is_strip and options.joining in ("tabs", "zipper"):
            tabs, seg.slits = _tabs_and_slits(seg, ctx, options, inward)
        seg.outline = _outline(seg, tabs, options)
        if is_strip:
            _stitching_holes(seg, ctx, options, glued, inward)
        if options.fold_lines:
            seg.folds += [R[r].copy() for r in range(1, seg.num_quads)]
        if options.labels:
            p, s_ = _label_segment(seg, options, segments, inward)
            placed += p
            skipped += s_
    return placed, skipped


@dataclass(frozen=True)
class _TubeSides:
    """What every part of one tube needs to know about its strips' sides (see :mod:`ctubes.fabrication.topology`)."""

    tube_index: int
    M: int
    S: int
    sides: np.ndarray  # (S, 2) gluing curve on each side of each strip
    degree: np.ndarray  # (S, 2) strips on each side's curve
    others: np.ndarray  # (S, 2, D) the other strips on each side's curve
    first: np.ndarray  # (S, 2) which of two glued strips carries the first tab
    lookup: np.ndarray  # (S, M - 1) segment holding each 3D quad
    arc: np.ndarray  # (M, N) arc length along every gluing curve, in drawing units

    @classmethod
    def of(cls, segments, tube, scale: float, tube_index: int) -> _TubeSides:
        N, S, M = tube.N, tube.num_strips, tube.M
        sides = side_curves(tube)
        arc = np.concatenate([np.zeros((1, N)), np.cumsum(np.linalg.norm(np.diff(tube.vertices, axis=0), axis=-1),
                                                          axis=0)]) * scale
        return cls(tube_index, M, S, sides, curve_degrees(sides, N)[sides], other_strips(sides, N),
                   tab_first(sides, N), _segment_lookup(segments, S, M, tube_index), arc)


def _find_neighbours(seg: Segment, ctx: _TubeSides) -> dict:
    """Fill ``seg.neighbour_sets`` / ``seg.neighbours``; returns which quads are glued on each side."""
    s = seg.quad_strip
    glued = {}
    for side in (0, 1):
        glued[side] = ctx.degree[s, side] >= 2
        nb = ctx.others[s, side]  # (n, D)
        ids = np.where(nb >= 0, ctx.lookup[np.clip(nb, 0, ctx.S - 1), seg.quad_j[:, None]], -1)
        seg.neighbour_sets[side] = ids
        seg.neighbours[side] = ids[:, 0]
    return glued


def _tabs_and_slits(seg: Segment, ctx: _TubeSides, options: FabricationOptions, inward) -> tuple[dict, list]:
    """Tabs ``(k0, k1, outer)`` to splice into each side's polyline, and zipper slits in the partner's plain edge."""
    R = seg.rulings
    tabs, slits = {0: [], 1: []}, []
    zipper = options.joining == "zipper"
    tab_polys = []
    body_path = MplPath(seg.body)
    body_info = body_edges(seg.body)
    for side in (0, 1):
        tabbed = ctx.degree[seg.quad_strip, side] == 2  # tabs only where exactly two strips meet
        carry = role_carriers(seg.quad_j, tabbed, ctx.first[seg.quad_strip, side], options.tab_quads,
                              "alternate" if zipper else options.tab_side)
        key = seg.quad_strip * (ctx.M + 1) + seg.quad_j // options.tab_quads
        for a, b in runs(carry):
            for a2, b2 in runs_by_key(key[a:b]):
                k0, k1 = a + a2, a + b2
                if zipper and not _whole_group(seg.quad_j, k0, k1, options.tab_quads):
                    continue  # its slit would be cut off on the partner
                base = R[k0:k1 + 1, side]
                into = inward[side][k0:k1 + 1].mean(axis=0)
                w = options.tab_width
                for _ in range(1 if zipper else 3):
                    if zipper:
                        outer = zipper_tab(base, into, w)
                    else:
                        corners = tab_polygon(base, into, w, options.tab_angle)
                        outer = None if corners is None else np.array(corners)
                    if outer is not None and tab_path_is_clear(base, outer, seg.body, tab_polys, body_path,
                                                               body_info):
                        tabs[side].append((k0, k1, outer))
                        tab_polys.append(np.concatenate([base, outer[::-1]]))
                        seg.folds.append(base.copy())
                        break
                    w *= 0.5
        if zipper:
            for a, b in runs(tabbed & ~carry):
                for a2, b2 in runs_by_key(key[a:b]):
                    k0, k1 = a + a2, a + b2
                    if not _whole_group(seg.quad_j, k0, k1, options.tab_quads):
                        continue
                    slit = zipper_slit(R[k0:k1 + 1, side], inward[side][k0:k1 + 1].mean(axis=0), options.tab_width)
                    if slit is not None and points_in_polygon(slit, seg.body).all():
                        slits.append(slit)
    return tabs, slits


def _outline(seg: Segment, tabs: dict, options: FabricationOptions) -> np.ndarray:
    """The cut outline: both sides with their tabs spliced in, counter-clockwise, offset for kerf and margin."""
    R, n = seg.rulings, seg.num_quads
    paths = {}
    for side in (0, 1):
        P, k, starts = [R[0, side]], 0, {t[0]: t for t in tabs[side]}
        while k < n:
            if k in starts:
                k0, k1, outer = starts[k]
                P += [*outer, R[k1, side]]
                k = k1
            else:
                P.append(R[k + 1, side])
                k += 1
        paths[side] = np.array(P)
    outline = np.concatenate([paths[1], paths[0][::-1]])
    if polygon_area(outline) < 0:
        outline = outline[::-1].copy()
    grow = options.outline_offset + (0.5 * options.kerf if options.kerf_compensation else 0.0)
    return offset_polygon(outline, grow) if grow else outline


def _stitching_holes(seg: Segment, ctx: _TubeSides, options: FabricationOptions, glued: dict, inward) -> None:
    """Stitching holes at matching gluing-curve arc lengths on both parts (``seg.holes``, ``seg.hole_keys``)."""
    R, n = seg.rulings, seg.num_quads
    stitched = {}
    for side in (0, 1):
        multi = ctx.degree[seg.quad_strip, side] >= 3  # no tab can join three parts: holes (topology.py)
        stitched[side] = glued[side] if options.joining == "holes" else (
            multi if options.joining in ("tabs", "zipper") else np.zeros(n, bool))
    if not any(stitched[side].any() for side in (0, 1)):
        return
    r_hole = 0.5 * options.hole_diameter - (0.5 * options.kerf if options.kerf_compensation else 0.0)
    for side in (0, 1):
        g = ctx.sides[seg.quad_strip, side]
        step = np.linalg.norm(np.diff(R[:, side], axis=0), axis=1)
        start = ctx.arc[seg.quad_j, g]
        for run_a, run_b in runs(stitched[side]):
            pts, index, edge = hole_positions(
                R[run_a:run_b + 1, side], start[run_a:run_b], step[run_a:run_b], options.hole_spacing,
                options.hole_inset, inward[side][run_a:run_b + 1], options.hole_inset + options.hole_diameter)
            seg.holes += [(float(x), float(y), max(r_hole, 1e-3)) for x, y in pts]
            # Which gluing-curve hole each is: (tube, curve, m) is the same on both glued parts.
            seg.hole_keys += [(ctx.tube_index, int(g[run_a + e]), int(m)) for m, e in zip(index, edge, strict=True)]


def _ruling_j(seg: Segment) -> np.ndarray:
    return np.concatenate([seg.quad_j, seg.quad_j[-1:] + 1])


def _segment_lookup(segments, num_strips: int, M: int, tube: int = 0) -> np.ndarray:
    """``(S, M - 1)`` index (into ``segments``) of the strip segment of tube ``tube`` holding each 3D quad."""
    table = np.full((num_strips, M - 1), -1, dtype=int)
    for k, seg in enumerate(segments):
        if seg.kind == "strip" and seg.tube == tube:
            table[seg.quad_strip, seg.quad_j] = k
    return table


def _whole_group(quad_j, k0: int, k1: int, size: int) -> bool:
    """Quads ``k0 .. k1 - 1`` are a whole tab group (not cut by a segment end), the same on both glued parts."""
    return quad_j[k0] % size == 0 and (quad_j[k1 - 1] + 1) % size == 0 and k1 - k0 == size


def runs_by_key(key) -> list[tuple[int, int]]:
    """Runs of equal consecutive values ``[a, b)``."""
    key = np.asarray(key)
    if not len(key):
        return []
    cut = np.flatnonzero(np.diff(key) != 0) + 1
    edges = [0, *cut.tolist(), len(key)]
    return list(zip(edges[:-1], edges[1:], strict=True))


def runs_by_rows(key) -> list[tuple[int, int]]:
    """Runs of equal consecutive rows ``[a, b)`` of a 2-D array.

    >>> runs_by_rows(np.array([[1, 2], [1, 2], [3, -1]]))
    [(0, 2), (2, 3)]
    """
    key = np.asarray(key)
    if not len(key):
        return []
    cut = np.flatnonzero((np.diff(key, axis=0) != 0).any(axis=1)) + 1
    edges = [0, *cut.tolist(), len(key)]
    return list(zip(edges[:-1], edges[1:], strict=True))


def _label_segment(seg: Segment, options: FabricationOptions, segments, inward) -> tuple[int, int]:
    R = seg.rulings
    n = seg.num_quads
    placer = LabelPlacer(R, seg.holes, options.label_height, options.min_label_height, cuts=seg.slits)
    mid = n // 2
    step = max(n // 8, 1)
    tries = [0] + [d for k in range(1, 5) for d in (k * step, -k * step)]
    heading = directions(R)
    placer.place(seg.id, mid, lambda r, h: 0.5 * (R[r, 0] + R[r, 1]), lambda r: heading[r], "id", tries=tries)
    seg.labels = placer.placed  # the same list: later placements land in it too
    if seg.kind != "strip":
        return len(placer.placed), placer.skipped
    jr = _ruling_j(seg)
    gap = 0.25 * options.label_height
    hole_band = {"holes": options.hole_inset + options.hole_diameter,
                 "zipper": 0.5 * options.tab_width + 0.25 * options.label_height}.get(options.joining, 0.0)
    small = 0.6 * options.label_height
    for side in (0, 1):
        nbrs = seg.neighbours[side]
        nset = seg.neighbour_sets.get(side, nbrs[:, None])
        # Index ticks every few quads, at the same directrix index on both parts of a glued edge.
        ticks = [r for r in range(1, n)
                 if options.tick_every and jr[r] % options.tick_every == 0 and nbrs[min(r, n - 1)] >= 0]
        batch, retry = [], []
        for r in ticks:
            p, u, L = side_frame(R, r, side)
            t0 = 0.05 * L
            tl = min(options.tick_length, 0.3 * L)
            line = np.array([p + t0 * u, p + (t0 + tl) * u])
            if seg.holes and np.min(np.hypot(*(np.array(seg.holes)[:, :2] - line[1]).T)) < 2 * options.hole_diameter:
                continue
            if seg.slits and segments_cross(line[:1], line[1:], *np.array(seg.slits).transpose(1, 0, 2)).any():
                continue
            seg.engrave.append(line)
            along = np.array([np.cos(heading[r]), np.sin(heading[r])])
            text = str(int(jr[r]))

            def where(rr, h, p=p, u=u, along=along, text=text, t0=t0, tl=tl):
                return p + u * (t0 + max(0.5 * tl, 0.5 * h + 0.1 * h)) + along * (0.5 * 0.7 * h * len(text) + 0.4 * h)

            x, y = where(r, small)
            batch.append((text, x, y, heading[r]))
            retry.append((text, r, where))
        # Index numbers in one vectorized pass; those that do not fit retry smaller, one by one.
        for ok, (text, r, where) in zip(placer.place_batch(batch, small, "index"), retry, strict=True):
            if not ok:
                placer.place(text, r, where, heading[r], "index", max_height=small * SHRINK)
        # The neighbour's id along each run of quads glued to the same segment.
        # a gluing curve shared by three or more strips names every other part on it
        for a, b in runs_by_rows(nset):
            if nbrs[a] < 0:
                continue
            r = (a + b) // 2
            if options.tick_every:
                # Between two ticks so the texts do not collide.
                r = min(max(a, r - (jr[r] % options.tick_every) + options.tick_every // 2), b)
            text = "to " + ",".join(segments[k].id for k in nset[a] if k >= 0)

            def where(rr, h, side=side):
                p, u, L = side_frame(R, rr, side)
                return p + u * (max(options.tick_length, hole_band) + gap + 0.5 * h)

            span = max((b - a) // 4, 1)
            placer.place(text, r, where, lambda rr: heading[rr], "neighbour",
                         tries=[0, span, -span, 2 * span, -2 * span])
    return len(placer.placed), placer.skipped


