"""The fabrication pipeline: unroll, chain, split, label, pack and write the files."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ctubes.core.unroll import unroll_quads, unrolled_quads
from ctubes.errors import InvalidInputError
from ctubes.fabrication.assembly import write_assembly_png
from ctubes.fabrication.cad import CAD_FORMATS, write_cad_files
from ctubes.fabrication.chain import Chain, chain_rulings, seam_chains
from ctubes.fabrication.drawing import SheetDrawing, Text, transform
from ctubes.fabrication.flatobj import strip_rulings_from_chain, write_flat_obj
from ctubes.fabrication.geometry import extent, min_area_angle, polygon_area
from ctubes.fabrication.glyphs import outline_texts
from ctubes.fabrication.joints import link_ends, splice_plates
from ctubes.fabrication.labels import chain_name
from ctubes.fabrication.nest import default_cell, grow_cells, nest, uses_sparrow
from ctubes.fabrication.options import FabricationOptions, resolve_scale
from ctubes.fabrication.overlap import first_partner, folded_quads, self_overlaps
from ctubes.fabrication.pack import pack_rectangles
from ctubes.fabrication.parts import build_parts, runs_by_key, runs_by_rows
from ctubes.fabrication.pdf import write_pdf, write_png
from ctubes.fabrication.result import FabricationResult
from ctubes.fabrication.segments import Segment, SheetTooSmallError, fit_angle, split_chain
from ctubes.fabrication.sides import orient_flat, quad_centres
from ctubes.fabrication.supports import support_strips, write_supports_obj
from ctubes.fabrication.svg import write_svg
from ctubes.fabrication.tabs import slit_shape
from ctubes.fabrication.topology import is_line_network

__all__ = [
    "build_parts", "draw_sheets", "fabricate", "FlatChain", "pack_segments", "plan", "resolve_scale", "runs_by_key",
    "runs_by_rows", "segment_chains", "sheet_jobs", "SHEET_WRITERS", "unroll_chains",
]


@dataclass
class FlatChain:
    """A chain unrolled: 3D quads, their flat images (model units) and where they come from."""

    name: str
    kind: str  # strip | support
    chain: Chain
    near: np.ndarray  # (Q, 2, 3)
    far: np.ndarray
    flat_near: np.ndarray  # (Q, 2, 2) model units
    flat_far: np.ndarray
    quad_strip: np.ndarray
    quad_j: np.ndarray
    tube: int = 0

    def rulings(self, scale: float = 1.0) -> np.ndarray:
        """(Q + 1, 2, 2) flat rulings, ``scale`` applied."""
        return scale * np.concatenate([self.flat_near[:1], self.flat_far], axis=0)


def unroll_chains(tube, options: FabricationOptions, first_chain: int = 0, tube_index: int | None = None):
    """Seam chains of the tube (and support patches when asked), unrolled in model units.

    ``first_chain`` offsets the chain letters; ``tube_index`` (several tubes) prefixes support ids.
    """
    if is_line_network(tube):
        # each graph edge's strip on its own: a graph has no cyclic order to chain across a seam
        chains, shift, error = [Chain((s,), False) for s in range(tube.num_strips)], None, None
    else:
        chains, shift, error = seam_chains(tube, options.chain_seams, options.closure_tolerance)
    S3 = tube.strips()
    out = []
    t = 0 if tube_index is None else tube_index
    for c, chain in enumerate(chains):
        near, far, qs, qj = chain_rulings(S3, chain)
        fn, ff = orient_flat(near, far, *unroll_quads(near, far), quad_centres(tube.directrix, qj), options.label_side)
        out.append(FlatChain(chain_name(first_chain + c), "strip", chain, near, far, fn, ff, qs, qj, t))
    if options.supports:
        P = support_strips(tube.directrix, tube.vertices)
        prefix = "P" if tube_index is None else f"P{tube_index + 1}."
        for i in range(tube.N):
            chain = Chain((i,), False)
            near, far, qs, qj = chain_rulings(P, chain)
            fn, ff = unroll_quads(near, far)
            out.append(FlatChain(f"{prefix}{i + 1}-", "support", chain, near, far, fn, ff, qs, qj, t))
    return out, shift, error


def _usable(options: FabricationOptions) -> tuple[float, float, float]:
    reserve = options.calibration_square + options.spacing if options.calibration_square > 0 else 0.0
    W = options.sheet_width - 2 * options.margin
    H = options.sheet_height - 2 * options.margin - reserve
    return W, H, reserve


def _pad(options: FabricationOptions) -> float:
    """Room kept around a segment when fitting it: tabs, offsets and the nesting grid's growth."""
    pad = max(options.outline_offset, 0.0) + (0.5 * options.kerf if options.kerf_compensation else 0.0)
    if options.joining in ("tabs", "zipper") or options.end_joint == "tab":
        pad += options.tab_width
    W, H, _ = _usable(options)
    cell = default_cell(W, H)
    return pad + (grow_cells(options.spacing + options.kerf, cell) + 1) * cell


def _restart(fc: FlatChain, start: int) -> FlatChain:
    """The loop chain ``fc`` unrolled from quad ``start`` on: its cut across the seam moves there."""
    if start % len(fc.quad_j) == 0:
        return fc
    roll = lambda a: np.roll(a, -start, axis=0)  # noqa: E731
    near, far = roll(fc.near), roll(fc.far)
    fn, ff = unroll_quads(near, far)
    if _turn(fn[0], ff[0]) * _turn(fc.flat_near[start], fc.flat_far[start]) < 0:  # keep the drawn face
        fn, ff = fn * [-1.0, 1.0], ff * [-1.0, 1.0]
    return FlatChain(fc.name, fc.kind, fc.chain, near, far, fn, ff, roll(fc.quad_strip), roll(fc.quad_j), fc.tube)


def _turn(near, far) -> float:
    """Orientation of a flat quad (the sign of its diagonals' cross product)."""
    d1, d2 = far[1] - near[0], far[0] - near[1]
    return float(d1[0] * d2[1] - d1[1] * d2[0])


def _prepare(fc: FlatChain, options: FabricationOptions, scale: float):
    """Flat rulings (drawing units), self-overlap pairs, first partners and strip width of a chain."""
    R = fc.rulings(scale)
    quads = unrolled_quads(scale * fc.flat_near, scale * fc.flat_far)
    pairs = self_overlaps(quads, loop=fc.chain.loop)
    partner = first_partner(pairs, len(quads)) if options.split_overlaps else None
    width = float(np.linalg.norm(R[:, 1] - R[:, 0], axis=1).max())
    return R, pairs, partner, width, quads


def _cyclic_start(fc: FlatChain, options: FabricationOptions, scale: float, W: float, H: float, pad: float,
                  count: int) -> FlatChain:
    """Where a closed chain (a loop) is best opened: the seam is only one of its cuts.

    A loop has no natural ends, so its cut positions are chosen cyclically: the
    chain is split from its seam and, unless that already gives the fewest
    possible (``count``, or the total length over ``max_segment_length``), from a
    few starts inside the first segment (a cyclic cover from the best start needs
    at most one segment fewer than from any fixed start); the start giving the
    fewest segments wins, the seam itself on ties.
    """
    Q = len(fc.quad_j)
    if not fc.chain.loop or fc.kind != "strip" or Q < 2:
        return fc

    def split(f):
        R, _, partner, _, _ = _prepare(f, options, scale)
        return split_chain(R, W, H, rotation=options.rotation, max_length=options.max_segment_length,
                           first_partner=partner, pad=pad, count=count)

    try:
        ranges = split(fc)
    except SheetTooSmallError:
        return fc  # reported by segment_chains
    R = fc.rulings(scale)
    total = float(np.linalg.norm(np.diff(R.mean(axis=1), axis=0), axis=1).sum())
    fewest = max(count, 1, int(np.ceil(total / options.max_segment_length - 1e-9)) if options.max_segment_length else 1)
    if len(ranges) <= fewest:
        return fc  # no start can do better
    first = ranges[0][1]
    best = (len(ranges), 0)
    for start in sorted({int(round(first * i / 4)) for i in range(1, 4)} - {0, Q}):
        try:
            n = len(split(_restart(fc, start)))
        except SheetTooSmallError:
            continue
        best = min(best, (n, start))
    return _restart(fc, best[1])


def segment_chains(flat_chains, options: FabricationOptions, scale: float, cuts: dict | None = None):
    """Split every chain into segments; returns the segments and the self-overlap report.

    Segments as large as a sheet are curved arcs that leave most of their sheet empty, so the
    cut positions are chosen for rows too: segments limited to a ``W x H / k`` box for ``k = 1 .. 4``,
    keeping the ``k`` whose rectangle packing needs the fewest sheets (then the fewest segments);
    ``cuts``, if given, receives the cuts of every ``k`` tried: ``{k: ((chain, q0, q1), ...)}``.
    A closed chain (``chain.loop``) is cut cyclically: ``segments = n`` gives ``n`` parts, one cut
    of which lies where the chain was opened, chosen by :func:`_cyclic_start`. Such a chain is
    replaced in ``flat_chains`` (in place) by its re-unrolled copy starting at that cut, so the
    segments' quad ranges index it.
    """
    W, H, _ = _usable(options)
    pad = _pad(options)
    counts = [0] * len(flat_chains)
    if options.segments > 0:
        lengths = [float(np.linalg.norm(np.diff(fc.rulings(scale).mean(axis=1), axis=0), axis=1).sum())
                   if fc.kind == "strip" else 0.0 for fc in flat_chains]
        total = sum(lengths)
        counts = [max(1, round(options.segments * L / total)) if L > 0 else 0 for L in lengths]
    for i, fc in enumerate(flat_chains):
        flat_chains[i] = _cyclic_start(fc, options, scale, W, H, pad, counts[i])
    prepared, overlaps = [], []
    for fc in flat_chains:
        R, pairs, partner, width, quads = _prepare(fc, options, scale)
        folded = folded_quads(quads)
        if len(folded):
            q = int(folded[0])
            overlaps.append({"chain": fc.name, "kind": "fold", "quads": (q, q), "count": int(len(folded)),
                             "at": [(int(fc.quad_strip[q]), int(fc.quad_j[q]))], "split": False})
        prepared.append((fc, R, pairs, partner, width))
    if options.segment_rows:
        choices = (options.segment_rows,)
    else:
        choices = (1,) if options.max_segment_length > 0 or options.segments > 0 else (1, 2, 3, 4)
    best = None
    for rows in choices:
        h = H / rows
        if rows > 1 and h - 2 * pad < 1.5 * max(p[4] for p in prepared) and best is not None:
            break
        try:
            ranges = [split_chain(R, W, h, rotation=options.rotation, max_length=options.max_segment_length,
                                  first_partner=partner, pad=pad, count=n)
                      for (_, R, _, partner, _), n in zip(prepared, counts, strict=True)]
        except SheetTooSmallError:
            if best is None:
                raise
            break
        if cuts is not None:
            cuts[rows] = tuple((c, q0, q1) for c, rr in enumerate(ranges) for q0, q1 in rr)
        sizes = []
        for (_, R, _, _, _), rr in zip(prepared, ranges, strict=True):
            for q0, q1 in rr:
                pts = R[q0:q1 + 1].reshape(-1, 2)
                a = _chord(R[q0:q1 + 1]) if options.rotation == "grain" else min_area_angle(pts)
                w, h_ = extent(pts, a)
                if not ((w <= W - 2 * pad and h_ <= H - 2 * pad) or (h_ <= W - 2 * pad and w <= H - 2 * pad)):
                    a = fit_angle(pts, W - 2 * pad, H - 2 * pad, options.rotation, _chord(R[q0:q1 + 1]))
                    w, h_ = extent(pts, 0.0 if a is None else a)
                sizes.append(np.array([w, h_]) + 2 * pad)
        sheets = 1 + max(p.sheet for p in pack_rectangles(sizes, W, H, gap=options.spacing + options.kerf,
                                                          allow_turn=options.rotation == "free"))
        score = (sheets, len(sizes))
        if best is None or score < best[0]:
            best = (score, ranges)
    segments = []
    for c, ((fc, R, pairs, _, _), ranges) in enumerate(zip(prepared, best[1], strict=True)):
        if len(pairs):
            cuts = {b for _, b in ranges}
            for qa, qb in _overlap_regions(pairs):
                overlaps.append({"chain": fc.name, "kind": "overlap", "quads": (int(qa), int(qb)),
                                 "at": [(int(fc.quad_strip[q]), int(fc.quad_j[q])) for q in (qa, qb)],
                                 "split": bool(options.split_overlaps and any(qa < x <= qb for x in cuts))})
        for k, (q0, q1) in enumerate(ranges):
            seg = Segment(id=f"{fc.name}{k + 1}", chain=c, kind=fc.kind, q0=q0, q1=q1, tube=fc.tube,
                          quad_strip=fc.quad_strip[q0:q1], quad_j=fc.quad_j[q0:q1], rulings=R[q0:q1 + 1])
            seg.fit_angle = fit_angle(seg.rulings.reshape(-1, 2), W - 2 * pad, H - 2 * pad, options.rotation,
                                      seg.chord_angle())
            segments.append(seg)
    return segments, overlaps


def _chord(R) -> float:
    m = R.mean(axis=1)
    d = m[-1] - m[0]
    return float(np.arctan2(d[1], d[0]))


def _overlap_regions(pairs) -> list[tuple[int, int]]:
    """One representative pair per cluster of overlapping quad pairs (the closest pair of each)."""
    P = np.asarray(pairs)
    order = np.lexsort((P[:, 1], P[:, 0]))
    P = P[order]
    out, current = [], None
    for qa, qb in P:
        if current is not None and qa <= current[2] + 1 and abs(qb - current[3]) <= 2 + (qa - current[2]):
            current[2], current[3] = max(current[2], qa), qb
            if qb - qa < current[1] - current[0]:
                current[0], current[1] = qa, qb
            continue
        if current is not None:
            out.append((current[0], current[1]))
        current = [qa, qb, qa, qb]
    if current is not None:
        out.append((current[0], current[1]))
    return out


def pack_segments(segments, options: FabricationOptions) -> int:
    """Orient and place every segment on a sheet (:func:`ctubes.fabrication.nest.nest`); returns the sheet count."""
    W, H, reserve = _usable(options)
    places = nest([seg.outline for seg in segments], W, H, gap=options.spacing + options.kerf,
                  rotation=options.rotation, chord_angles=[seg.chord_angle() for seg in segments],
                  fit_angles=[seg.fit_angle for seg in segments], engine=options.nesting,
                  time_limit=options.nest_time, seed=options.nest_seed)
    for seg, pl in zip(segments, places, strict=True):
        seg.angle = pl.angle
        seg.offset = (options.margin + pl.offset[0], options.margin + reserve + pl.offset[1])
        seg.sheet = pl.sheet
    return 1 + max((s.sheet for s in segments), default=-1)


def draw_sheets(segments, num_sheets: int, options: FabricationOptions, scale: float) -> list[SheetDrawing]:
    """Sheet drawings: placed outlines, holes, fold lines, labels, calibration square."""
    sheets = [SheetDrawing(k, options.sheet_width, options.sheet_height) for k in range(num_sheets)]
    for seg in segments:
        sh = sheets[seg.sheet]
        T = lambda P, seg=seg: transform(P, seg.angle, seg.offset)  # noqa: E731
        sh.outlines.append(T(seg.outline))
        sh.parts.append(seg.id)
        sh.part_area += abs(polygon_area(seg.outline))
        for x, y, r in seg.holes:
            cx, cy = T(np.array([x, y]))
            sh.circles.append((float(cx), float(cy), r))
        sh.cut_lines += [T(slit_shape(P, seg.slit_width)) for P in seg.slits]
        sh.score += [T(P) for P in seg.folds]
        sh.score_kinds += list(seg.fold_kinds) or ["valley"] * len(seg.folds)
        sh.engrave += [T(P) for P in seg.engrave]
        for lab in seg.labels:
            x, y = T(np.array([lab.x, lab.y]))
            sh.texts.append(Text(lab.text, float(x), float(y), float(np.degrees(lab.angle + seg.angle)), lab.height,
                                 lab.kind))
    c = options.calibration_square
    for sh in sheets:
        m = options.margin
        if c > 0:
            sh.outlines.append(np.array([[m, m], [m + c, m], [m + c, m + c], [m, m + c]], dtype=float))
            h = min(0.5 * c, options.label_height * 1.5)
            note = (f"{c:g} {options.units} square | sheet {sh.index + 1}/{num_sheets} | scale {scale:.6g} "
                    f"{options.units}/model unit")
            sh.texts.append(Text(note, m + c + options.spacing + 0.5 * 0.7 * h * len(note), m + 0.5 * c, 0.0, h,
                                 "note"))
        if options.text_outlines:
            outline_texts(sh)
    return sheets


def fabricate(tube, options: FabricationOptions | None = None, out_dir=".", *, directrix_splines=None,
              name: str = "ctubes", metrics: dict | None = None, connectors=(), sheet_writer=None
              ) -> FabricationResult:
    """Write cutting files for ``tube`` into ``out_dir``.

    Writes ``strips.svg``, ``strips.dxf``, ``strips.pdf``, ``strips_flat.obj``,
    ``supports.obj``, ``strips.png``, ``assembly.png`` (the tube with each part's id where it
    goes), ``tube.3dm`` and ``tube.glb`` (:mod:`ctubes.fabrication.cad`) as selected by ``options.formats``,
    each atomically; with several sheets also ``strips_sheet<k>.svg`` / ``.dxf``
    (``options.per_sheet_files``).

    Parameters
    ----------
    tube : ctubes.Tube, ctubes.variants.line_network.NetworkTube or a list of them
        Several tubes (a network) share the sheets; each gets its own ``supports_tube<k>.obj``
        and ``tube<kk>_`` prefixed groups (as in a network's ``tube.obj``) in ``strips_flat.obj``. A
        NetworkTube's strips are one chain each (never chained across a seam); a glued edge is labelled with every
        other part on its gluing curve, tabs only join curves of exactly two strips and
        curves of three or more get stitching holes (:mod:`ctubes.fabrication.topology`).
    options : FabricationOptions, optional
    out_dir : str or Path
        Created if missing.
    directrix_splines : list of (control_points (K, 3), closed), optional
        One per tube: ``tube.3dm`` then holds each directrix as its spline's exact NURBS curve.
    name : str
        The design's name, for ``tube.3dm`` and ``tube.glb``.
    metrics : dict, optional
        Stored in ``tube.3dm``'s user strings.
    connectors : list of (V (n, 3), F (f, 3 or 4)), optional
        A network's connector meshes, drawn grey in ``assembly.png``.
    sheet_writer : callable, optional
        Given the jobs of :func:`sheet_jobs`, has them done (``ctubes.runs.sidecar`` does them in a second process
        while this one writes the rest) instead of writing the sheet files here. Their files are in the result
        either way; whether they were written is then the caller's to check.

    Returns
    -------
    FabricationResult

    Examples
    --------
    >>> import tempfile, ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("circle", 12), 61, closed=True)
    >>> tube = ctubes.build_tube(X, ctubes.regular_polygon(4, 0.2))
    >>> res = fabricate(tube, FabricationOptions(scale=40, formats=("svg",)), tempfile.mkdtemp())
    >>> res.strips, res.chains, res.sheets, sorted(res.files)
    (4, 4, 1, ['svg'])
    """
    options = FabricationOptions() if options is None else options
    tubes = _as_tubes(tube)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = plan(tubes, options)
    segments, sheets, flat_chains = result.pop("segments"), result.pop("drawings"), result.pop("flat_chains")
    many = len(tubes) > 1
    res: FabricationResult = result.pop("result")
    fmts = set(options.formats)
    if sheet_writer is None:
        res.files.update(_write_sheets(sheets, options, out))
    else:
        jobs = sheet_jobs(sheets, options, out)
        sheet_writer(jobs)
        res.files.update({key: args[0] for key, _, args, _ in jobs})
    if "obj" in fmts:
        res.files["obj"] = out / "strips_flat.obj"
        _write_flat_chains(res.files["obj"], flat_chains, many)
    if "assembly" in fmts:
        res.files["assembly"] = out / "assembly.png"
        write_assembly_png(res.files["assembly"], tubes, segments, connectors=connectors)
    if "supports" in fmts:
        for t, tb in enumerate(tubes):
            file_name = f"supports_tube{t}.obj" if many else "supports.obj"
            res.files[file_name.removesuffix(".obj") if many else "supports"] = out / file_name
            write_supports_obj(out / file_name, tb.directrix, tb.vertices, options.beam_width / res.scale,
                               options.beam_height / res.scale)
    if fmts & set(CAD_FORMATS):
        res.files.update(write_cad_files(tubes, out, options, res.scale, sheets, directrix_splines=directrix_splines,
                                         name=name, metrics=metrics))
    return res


def sheet_jobs(sheets, options: FabricationOptions, out: Path) -> list[tuple[str, str, tuple, dict]]:
    """The writes of the sheet drawings as SVG, DXF (also one file per sheet), PDF and PNG that ``options.formats``
    asks for, in that order: ``(key, writer, args, kwargs)`` with ``key`` the file's kind in
    ``FabricationResult.files``, ``writer`` one of :data:`SHEET_WRITERS` and ``args[0]`` the file's path."""
    colors = {"cut": options.cut_color, "cut_inner": options.inner_cut_color, "score": options.score_color,
              "engrave": options.engrave_color}
    fmts, jobs = set(options.formats), []
    if "svg" in fmts:
        jobs.append(("svg", "svg", (out / "strips.svg", sheets, options.units, colors, options.stroke_width,
                                    options.mm_per_unit), {}))
    if "dxf" in fmts:
        jobs.append(("dxf", "dxf", (out / "strips.dxf", sheets, options.units, colors, options.dxf_version), {}))
    if options.per_sheet_files and len(sheets) > 1 and fmts & {"svg", "dxf"}:
        for k, sheet in enumerate(sheets, start=1):
            if "svg" in fmts:
                jobs.append((f"svg_sheet{k}", "svg", (out / f"strips_sheet{k}.svg", [sheet], options.units, colors,
                                                      options.stroke_width, options.mm_per_unit), {"borders": False}))
            if "dxf" in fmts:
                jobs.append((f"dxf_sheet{k}", "dxf", (out / f"strips_sheet{k}.dxf", [sheet], options.units, colors,
                                                      options.dxf_version), {"borders": False}))
    if "pdf" in fmts:
        jobs.append(("pdf", "pdf", (out / "strips.pdf", sheets, colors, options.mm_per_unit, options.print_page), {}))
    if "png" in fmts:
        jobs.append(("png", "png", (out / "strips.png", sheets, colors, options.mm_per_unit, options.png_dpi), {}))
    return jobs


def _write_dxf(*args, **kwargs) -> None:
    from ctubes.fabrication.dxf import write_dxf  # ezdxf takes a quarter of a second to import: only if asked

    write_dxf(*args, **kwargs)


#: The writer of each kind of sheet job (:func:`sheet_jobs`); ``ctubes.runs.sidecar.WRITERS`` names the same.
SHEET_WRITERS = {"svg": write_svg, "dxf": _write_dxf, "pdf": write_pdf, "png": write_png}


def _write_sheets(sheets, options: FabricationOptions, out: Path) -> dict:
    """Write the sheet drawings (:func:`sheet_jobs`) in this process; returns ``{kind: path}``."""
    files = {}
    for key, writer, args, kwargs in sheet_jobs(sheets, options, out):
        SHEET_WRITERS[writer](*args, **kwargs)
        files[key] = args[0]
    return files


def _write_flat_chains(path: Path, flat_chains, many: bool) -> None:
    """Every flat strip and support as an OBJ group, the chains stacked along y."""
    flats, y = [], 0.0
    for fc in flat_chains:
        R = fc.rulings()
        shift = np.array([-R[..., 0].min(), y - R[..., 1].min()])
        y += float(np.ptp(R[..., 1])) * 1.05 + 1e-9
        for s in sorted(set(fc.chain.strips)):
            F = strip_rulings_from_chain(fc.flat_near, fc.flat_far, fc.quad_strip, s, fc.quad_j) + shift
            flats.append((fc.tube, fc.kind, s, F))
    flats.sort(key=lambda t: (t[0], t[1] != "strip", t[2]))
    # the network's tube.obj names its groups tube<kk>_strip_<s> (ctubes.runs.network.write_network_obj)
    names = [(f"tube{t:02d}_" if many else "") + (f"strip_{s}" if kind == "strip" else f"support_{s}")
             for t, kind, s, _ in flats]
    write_flat_obj(path, [F for *_, F in flats], names)


def _as_tubes(tube) -> list:
    tubes = [tube] if hasattr(tube, "vertices") else list(tube)
    if not tubes or not all(hasattr(t, "vertices") and hasattr(t, "directrix") for t in tubes):
        raise InvalidInputError(f"tube: expected a ctubes.Tube, a NetworkTube or a non-empty list of them, received "
                                f"{type(tube).__name__}")
    return tubes


def _lay_out(flat_chains, tubes, options: FabricationOptions, scale: float, cut):
    """The segments ``cut = segment_chains(flat_chains, ...)`` joined, labelled and nested.

    Returns the segments, the overlap report, the labels placed and skipped, and the number of sheets.
    """
    segments, overlaps = cut
    link_ends(segments, flat_chains)
    if options.end_joint == "splice":
        W, H, _ = _usable(options)
        segments += splice_plates(segments, flat_chains, tubes, scale, options.splice_length, options.label_side,
                                  (W - 2 * _pad(options), H - 2 * _pad(options)), options.rotation)
    placed = skipped = 0
    for t, tb in enumerate(tubes):
        p, k = build_parts(segments, tb, options, scale, t)
        placed, skipped = placed + p, skipped + k
    return segments, overlaps, placed, skipped, pack_segments(segments, options)


def _nested_rows(flat_chains, tubes, options: FabricationOptions, scale: float):
    """:func:`segment_chains` and :func:`_lay_out`, with the rows of the cuts checked by nesting where it matters.

    :func:`segment_chains` picks the rows of its cuts by packing the segments' bounding boxes, which
    cannot see curved parts nest into each other: a C-shaped arc leaves most of its box empty, and
    cut shorter it nests with the others. So where the segmenter chose the rows itself (no
    ``segment_rows``, ``segments`` or ``max_segment_length``), sparrow nests, and the sheets exceed
    what the parts' area needs, every other row count (1 to 4) is cut and nested too; the fewest
    sheets win, the segmenter's choice on ties. Returns the chains (re-cut loops replaced, as by
    :func:`segment_chains`) and :func:`_lay_out`'s values.
    """
    original, cuts = list(flat_chains), {}
    cut = segment_chains(flat_chains, options, scale, cuts)
    best = (flat_chains, *_lay_out(flat_chains, tubes, options, scale, cut))
    if options.segment_rows or options.segments or options.max_segment_length or not uses_sparrow(options.nesting):
        return best
    W, H, _ = _usable(options)
    tried = {tuple((seg.chain, seg.q0, seg.q1) for seg in cut[0])}
    for rows in (1, 2, 3, 4):
        least = np.ceil(sum(abs(polygon_area(seg.outline)) for seg in best[1]) / (W * H) - 1e-9)
        if best[-1] <= max(least, 1):
            break
        if cuts.get(rows) in tried:
            continue  # the segmenter cut these rows as it chose: nothing new to nest
        chains, rowed = list(original), replace(options, segment_rows=rows)
        try:
            cut = segment_chains(chains, rowed, scale)
        except SheetTooSmallError:
            continue
        key = tuple((seg.chain, seg.q0, seg.q1) for seg in cut[0])
        if key in tried:
            continue
        tried.add(key)
        found = (chains, *_lay_out(chains, tubes, rowed, scale, cut))
        if found[-1] < best[-1]:
            best = found
    return best


def plan(tube, options: FabricationOptions) -> dict:
    """Everything :func:`fabricate` computes before writing: chains, segments, sheet drawings, result.

    Parameters
    ----------
    tube : ctubes.Tube, ctubes.variants.line_network.NetworkTube or a list of them
        Several tubes (a network) share the sheets; their chains are lettered on.
    options : FabricationOptions

    Returns
    -------
    dict
        ``flat_chains`` (list of FlatChain), ``segments`` (list of Segment), ``drawings``
        (list of SheetDrawing) and ``result`` (FabricationResult without files).
    """
    tubes = _as_tubes(tube)
    many = len(tubes) > 1
    scale = resolve_scale(tubes[0], options)
    flat_chains, shifts, warnings = [], [], []
    for t, tb in enumerate(tubes):
        first = sum(fc.kind == "strip" for fc in flat_chains)
        fcs, shift, error = unroll_chains(tb, options, first, t if many else None)
        flat_chains += fcs
        shifts.append(shift)
        if getattr(tb, "closed_directrix", False) and shift is None and options.chain_seams and error is not None:
            warnings.append(f"{f'tube {t + 1}: ' if many else ''}closed directrix but the ends do not match "
                            f"(closure error {error:.3g} > {options.closure_tolerance:g}): strips not chained "
                            "across the seam")
    flat_chains, segments, overlaps, placed, skipped, num_sheets = _nested_rows(flat_chains, tubes, options, scale)
    drawings = draw_sheets(segments, num_sheets, options, scale)
    crossings = [o for o in overlaps if o["kind"] == "overlap"]
    if crossings and not options.split_overlaps:
        warnings.append(f"{len(crossings)} self-overlap(s) in flat strips left unsplit (split_overlaps = false)")
    for o in overlaps:
        if o["kind"] == "fold":
            s, j = o["at"][0]
            warnings.append(f"chain {o['chain']}: {o['count']} flat quad(s) fold over, first at strip {s}, j = {j}: "
                            "the 3D strip crosses its edge of regression (negative gluing-edge length, eq. (8)), "
                            "so neighbouring quads overlap; optimize with the gluing_edges term")
    if skipped:
        warnings.append(f"{skipped} label(s) did not fit at min_label_height and were left out")
    res = FabricationResult(strips=sum(tb.num_strips for tb in tubes),
                            chains=sum(fc.kind == "strip" for fc in flat_chains),
                            segments=len(segments), sheets=num_sheets,
                            material_use=tuple(round(d.material_use, 6) for d in drawings), scale=scale,
                            units=options.units, shift=shifts[0] if not many else None, overlaps=overlaps,
                            labels=placed, labels_skipped=skipped, warnings=warnings,
                            sheet_parts=[list(d.parts) for d in drawings])
    return {"flat_chains": flat_chains, "segments": segments, "drawings": drawings, "result": res, "tubes": tubes}
