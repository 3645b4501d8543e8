"""The part builder: outlines, tabs, zipper slits, stitching holes, fold lines and labels of every segment.

:func:`ctubes.fabrication.layout.fabricate` unrolls and splits the strips into segments; this module turns
each segment into a part to cut (it fills the segment's ``outline``, ``body``, ``folds``, ``holes``,
``slits`` and ``labels``), from the strips' gluing topology (:mod:`ctubes.fabrication.topology`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctubes.fabrication.folds import fold_angles, thin_folds
from ctubes.fabrication.geometry import (
    offset_polygon,
    points_in_polygon,
    polygon_area,
    prepared_polygon,
    segments_cross,
)
from ctubes.fabrication.joints import end_tab, label_ends
from ctubes.fabrication.labels import SHRINK, LabelPlacer, directions, side_frame
from ctubes.fabrication.options import FabricationOptions
from ctubes.fabrication.segments import Segment
from ctubes.fabrication.sides import quad_centres
from ctubes.fabrication.tabs import (
    body_edges,
    hole_positions,
    role_carriers,
    runs,
    slit_shape,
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

    Joints are decided for all the tube's parts at once, so that both parts of a glued edge
    agree: a zipper tab is kept only with its slit (and the other way round), and a stitching
    hole only where every part on its gluing curve has room for it.

    Returns
    -------
    (labels placed, labels skipped)
    """
    ctx = _TubeSides.of(segments, tube, scale, tube_index)
    mine = [seg for seg in segments if seg.tube == tube_index]
    inward, glued = {}, {}
    for seg in mine:
        body = np.concatenate([seg.rulings[:, 1], seg.rulings[::-1, 0]])
        seg.body = body if polygon_area(body) > 0 else body[::-1].copy()
        inward[id(seg)] = _inward(seg.rulings)
        glued[id(seg)] = _find_neighbours(seg, ctx) if seg.kind == "strip" else {}
        seg.slits, seg.folds, seg.fold_kinds = [], [], []
        seg.slit_width = max(options.thickness - (options.kerf if options.kerf_compensation else 0.0), 0.0)
    tabs = _joined_tabs(mine, ctx, options, inward)
    for seg in mine:
        ends = _end_tab(seg, tabs[id(seg)], options)
        seg.outline = _outline(seg, tabs[id(seg)], ends, options)
        if options.fold_lines:
            _score(seg, segments, ctx, options, tabs[id(seg)], ends)
    _stitching_holes(mine, ctx, options, glued, inward)
    placed = skipped = 0
    if options.labels:
        for seg in mine:
            p, s_ = _label_segment(seg, options, segments, inward[id(seg)])
            placed += p
            skipped += s_
    return placed, skipped


def _inward(R) -> dict:
    """Unit vectors along the rulings into the part from each side: ``{side: (n + 1, 2)}``."""
    A, B = R[:, 0], R[:, 1]
    out = {0: B - A, 1: A - B}
    return {side: v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), TINY) for side, v in out.items()}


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
    curve_degree: np.ndarray  # (N,) strips on each gluing curve
    strips3: np.ndarray  # (S, M, 2, 3) the 3D rulings of every strip
    directrix: np.ndarray  # (M, 3)

    @classmethod
    def of(cls, segments, tube, scale: float, tube_index: int) -> _TubeSides:
        N, S, M = tube.N, tube.num_strips, tube.M
        sides = side_curves(tube)
        arc = np.concatenate([np.zeros((1, N)), np.cumsum(np.linalg.norm(np.diff(tube.vertices, axis=0), axis=-1),
                                                          axis=0)]) * scale
        degree = curve_degrees(sides, N)
        return cls(tube_index, M, S, sides, degree[sides], other_strips(sides, N), tab_first(sides, N),
                   _segment_lookup(segments, S, M, tube_index), arc, degree, tube.strips(), tube.directrix)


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


def _joined_tabs(mine, ctx: _TubeSides, options: FabricationOptions, inward) -> dict:
    """Side tabs ``{id(seg): {side: [(k0, k1, outer)]}}`` of every part; fills ``seg.slits`` (zipper)."""
    found = {id(seg): ({0: [], 1: []}, []) for seg in mine}
    if options.joining in ("tabs", "zipper"):
        for seg in mine:
            if seg.kind == "strip":
                found[id(seg)] = _tabs_and_slits(seg, ctx, options, inward[id(seg)])
    if options.joining == "zipper":
        # A zipper tab needs its slit on the partner and a slit its tab: keep the groups that have both.
        tab_keys = {t[3] for tabs, _ in found.values() for side in (0, 1) for t in tabs[side]}
        slit_keys = {key for _, slits in found.values() for _, key in slits}
        both = tab_keys & slit_keys
        found = {k: ({side: [t for t in tabs[side] if t[3] in both] for side in (0, 1)},
                     [(sl, key) for sl, key in slits if key in both]) for k, (tabs, slits) in found.items()}
    out = {}
    for seg in mine:
        tabs, slits = found[id(seg)]
        seg.slits = [sl for sl, _ in slits]
        out[id(seg)] = {side: [t[:3] for t in tabs[side]] for side in (0, 1)}
    return out


def _tabs_and_slits(seg: Segment, ctx: _TubeSides, options: FabricationOptions, inward) -> tuple[dict, list]:
    """Candidate tabs ``(k0, k1, outer, key)`` on each side and zipper slits ``(slit, key)`` of one part.

    ``key`` names the tab group on its gluing curve, the same on both glued parts (None for glue tabs).
    """
    R = seg.rulings
    tabs, slits = {0: [], 1: []}, []
    zipper = options.joining == "zipper"
    tab_polys = []
    body_path = prepared_polygon(seg.body)
    body_info = body_edges(seg.body)
    tq = options.tab_quads
    for side in (0, 1):
        tabbed = ctx.degree[seg.quad_strip, side] == 2  # tabs only where exactly two strips meet
        carry = role_carriers(seg.quad_j, tabbed, ctx.first[seg.quad_strip, side], tq,
                              "alternate" if zipper else options.tab_side)
        for k0, k1, key in _groups(seg, ctx, carry, side, tq, zipper):
            base = R[k0:k1 + 1, side]
            into = inward[side][k0:k1 + 1].mean(axis=0)
            w = options.tab_width
            for _ in range(1 if zipper else 3):
                if zipper:
                    outer = zipper_tab(base, into, w)
                else:
                    corners = tab_polygon(base, into, w, options.tab_angle)
                    outer = None if corners is None else np.array(corners)
                if outer is not None and tab_path_is_clear(base, outer, seg.body, tab_polys, body_path, body_info):
                    tabs[side].append((k0, k1, outer, key))
                    tab_polys.append(np.concatenate([base, outer[::-1]]))
                    break
                w *= 0.5
        if zipper:
            for k0, k1, key in _groups(seg, ctx, tabbed & ~carry, side, tq, True):
                slit = zipper_slit(R[k0:k1 + 1, side], inward[side][k0:k1 + 1].mean(axis=0), options.tab_width)
                if slit is not None and points_in_polygon(slit, seg.body).all():
                    slits.append((slit, key))
    return tabs, slits


def _groups(seg: Segment, ctx: _TubeSides, mask, side: int, size: int, whole: bool):
    """Tab groups ``(k0, k1, key)`` of the quads in ``mask`` on ``side``.

    With ``whole``, only groups that neither this part's nor the partner's segment ends cut
    (a zipper tab's slit must lie on one partner part, in full).
    """
    key = seg.quad_strip * (ctx.M + 1) + seg.quad_j // size
    for a, b in runs(mask):
        for a2, b2 in runs_by_key(key[a:b]):
            k0, k1 = a + a2, a + b2
            s, g = int(seg.quad_strip[k0]), int(ctx.sides[seg.quad_strip[k0], side])
            if whole:
                if not _whole_group(seg.quad_j, k0, k1, size):
                    continue
                partner = ctx.others[s, side, 0]
                owner = ctx.lookup[partner, seg.quad_j[k0:k1]] if partner >= 0 else np.array([-1])
                if owner.min() < 0 or (owner != owner[0]).any():
                    continue
            yield k0, k1, (ctx.tube_index, g, int(seg.quad_j[k0]) // size)


def _end_tab(seg: Segment, tabs: dict, options: FabricationOptions):
    """The glue tab on a strip segment's end ruling (``end_joint = "tab"``), or None."""
    if options.end_joint != "tab" or seg.kind != "strip" or seg.next < 0 or options.tab_width <= 0:
        return None
    R = seg.rulings
    others = [np.concatenate([R[k0:k1 + 1, side], outer[::-1]]) for side in (0, 1) for k0, k1, outer in tabs[side]]
    return end_tab(seg, options.tab_width, options.tab_angle, others)


def _score(seg: Segment, segments, ctx: _TubeSides, options: FabricationOptions, tabs: dict, ends) -> None:
    """Score lines of a part with their kinds: the rulings bent enough and apart enough, and the tab bases."""
    R, n = seg.rulings, seg.num_quads
    inside = options.label_side == "inside"
    if seg.kind in ("strip", "splice"):
        qs, qj = seg.quad_strip, seg.quad_j
        if ends is not None:  # the end tab folds along the end ruling onto the next part's first quad
            nxt = segments[seg.next]
            qs, qj = np.r_[qs, nxt.quad_strip[:1]], np.r_[qj, nxt.quad_j[:1]]
        near, far = ctx.strips3[qs, qj], ctx.strips3[qs, qj + 1]
        angle, valley = fold_angles(near, far, quad_centres(ctx.directrix, qj), inside)
    else:  # supports: no 3D partner to measure, every ruling is scored
        angle, valley = np.full(n - 1, 180.0), np.ones(n - 1, bool)
    lines = R[1:len(angle) + 1]
    keep = thin_folds(lines, angle, options.min_fold_angle, 2.0 * options.kerf)
    for r in np.flatnonzero(keep):
        seg.folds.append(lines[r].copy())
        seg.fold_kinds.append("valley" if valley[r] else "mountain")
    # Tabs fold towards the inside of the tube, under their partner.
    tab_kind = "valley" if inside else "mountain"
    for side in (0, 1):
        for k0, k1, _ in tabs[side]:
            seg.folds.append(R[k0:k1 + 1, side].copy())
            seg.fold_kinds.append(tab_kind)


def _outline(seg: Segment, tabs: dict, ends, options: FabricationOptions) -> np.ndarray:
    """The cut outline: both sides with their tabs (and end tab) spliced in, counter-clockwise, offset for kerf."""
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
    outline = np.concatenate([paths[1], np.empty((0, 2)) if ends is None else ends, paths[0][::-1]])
    if polygon_area(outline) < 0:
        outline = outline[::-1].copy()
    grow = options.outline_offset + (0.5 * options.kerf if options.kerf_compensation else 0.0)
    return offset_polygon(outline, grow) if grow else outline


def _stitching_holes(mine, ctx: _TubeSides, options: FabricationOptions, glued: dict, inward) -> None:
    """Stitching holes at matching gluing-curve arc lengths on every part of a curve (``seg.holes``, ``hole_keys``).

    A hole is kept only where every part on its gluing curve has it clear of its segment
    ends, so that none is left without its partners.
    """
    found = {id(seg): _hole_candidates(seg, ctx, options, glued[id(seg)], inward[id(seg)])
             for seg in mine if seg.kind == "strip"}
    total: dict = {}
    for cands in found.values():
        for *_, key, ok in cands:
            n, k = total.get(key, (0, 0))
            total[key] = (n + 1, k + ok)
    for seg in mine:
        for x, y, r, key, _ in found.get(id(seg), []):
            n, k = total[key]
            if n == k == ctx.curve_degree[key[1]]:
                seg.holes.append((x, y, r))
                seg.hole_keys.append(key)


def _hole_candidates(seg: Segment, ctx: _TubeSides, options: FabricationOptions, glued: dict, inward) -> list:
    """Every stitching hole of one part: ``(x, y, radius, (tube, curve, m), clear of the segment ends)``."""
    R, n = seg.rulings, seg.num_quads
    stitched = {}
    for side in (0, 1):
        multi = ctx.degree[seg.quad_strip, side] >= 3  # no tab can join three parts: holes (topology.py)
        stitched[side] = glued[side] if options.joining == "holes" else (
            multi if options.joining in ("tabs", "zipper") else np.zeros(n, bool))
    r_hole = max(0.5 * options.hole_diameter - (0.5 * options.kerf if options.kerf_compensation else 0.0), 1e-3)
    margin = options.hole_inset + options.hole_diameter
    out = []
    for side in (0, 1):
        g = ctx.sides[seg.quad_strip, side]
        step = np.linalg.norm(np.diff(R[:, side], axis=0), axis=1)
        start = ctx.arc[seg.quad_j, g]
        for a, b in runs(stitched[side]):
            args = (R[a:b + 1, side], start[a:b], step[a:b], options.hole_spacing, options.hole_inset,
                    inward[side][a:b + 1])
            pts, index, edge = hole_positions(*args, 0.0)
            clear = {(int(m), int(e)) for _, m, e in zip(*hole_positions(*args, margin), strict=True)}
            for (x, y), m, e in zip(pts, index, edge, strict=True):
                # Which gluing-curve hole it is: (tube, curve, m) is the same on every part of the curve.
                out.append((float(x), float(y), r_hole, (ctx.tube_index, int(g[a + e]), int(m)),
                            (int(m), int(e)) in clear))
    return out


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
    cuts = [np.array([P[k], P[k + 1]]) for sl in seg.slits for P in [slit_shape(sl, seg.slit_width)]
            for k in range(len(P) - 1)]
    placer = LabelPlacer(R, seg.holes, options.label_height, options.min_label_height, cuts=cuts)
    mid = n // 2
    step = max(n // 8, 1)
    tries = [0] + [d for k in range(1, 5) for d in (k * step, -k * step)]
    heading = directions(R)
    placer.place(seg.id, mid, lambda r, h: 0.5 * (R[r, 0] + R[r, 1]), lambda r: heading[r], "id", tries=tries)
    seg.labels = placer.placed  # the same list: later placements land in it too
    if seg.kind == "strip":
        label_ends(placer, seg, segments, heading)
        jr = _ruling_j(seg)
        for side in (0, 1):
            _label_ticks(placer, seg, side, options, heading, jr)
            _label_neighbours(placer, seg, side, options, segments, heading, jr)
    if options.side_mark and seg.kind in ("strip", "splice"):  # supports have no inside
        text = f"this side {'in' if options.label_side == 'inside' else 'out'}"
        quarter = max(n // 4, 1)
        placer.place(text, mid, lambda r, h: 0.5 * (R[r, 0] + R[r, 1]), lambda r: heading[r], "side",
                     max_height=0.6 * options.label_height,
                     tries=[quarter, -quarter, 2 * step, -2 * step, 3 * step, -3 * step, step, -step])
    return len(placer.placed), placer.skipped


def _label_ticks(placer, seg: Segment, side: int, options: FabricationOptions, heading, jr) -> None:
    """Index ticks every few quads, at the same directrix index on both parts of a glued edge, and their numbers."""
    R, n = seg.rulings, seg.num_quads
    nbrs = seg.neighbours[side]
    small = 0.6 * options.label_height
    every = options.tick_every
    ticks = [r for r in range(1, n) if every and jr[r] % every == 0 and nbrs[min(r, n - 1)] >= 0]
    cuts = np.array(placer.cut_lines()).reshape(-1, 2, 2)
    batch, retry = [], []
    for r in ticks:
        p, u, L = side_frame(R, r, side)
        t0 = 0.05 * L
        tl = min(options.tick_length, 0.3 * L)
        line = np.array([p + t0 * u, p + (t0 + tl) * u])
        if seg.holes and np.min(np.hypot(*(np.array(seg.holes)[:, :2] - line[1]).T)) < 2 * options.hole_diameter:
            continue
        if len(cuts) and segments_cross(line[:1], line[1:], cuts[:, 0], cuts[:, 1]).any():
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


def _label_neighbours(placer, seg: Segment, side: int, options: FabricationOptions, segments, heading, jr) -> None:
    """The neighbour's id along each run of quads glued to the same segment.

    A gluing curve shared by three or more strips names every other part on it.
    """
    R = seg.rulings
    nbrs = seg.neighbours[side]
    nset = seg.neighbour_sets.get(side, nbrs[:, None])
    gap = 0.25 * options.label_height
    hole_band = {"holes": options.hole_inset + options.hole_diameter,
                 "zipper": 0.5 * options.tab_width + 0.25 * options.label_height}.get(options.joining, 0.0)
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
        placer.place(text, r, where, lambda rr: heading[rr], "neighbour", tries=[0, span, -span, 2 * span, -2 * span])
