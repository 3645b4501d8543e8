"""Laser jobs, checked on the written SVG and DXF (issue 12): operation order, R12 units, fold styles and
filtering, the drawn face, labels that never overlap, text as outlines."""

from __future__ import annotations

import ezdxf
import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from _fabcheck import (
    ORDER,
    assign_parts,
    layer_order_violations,
    match_segments,
    overlapping_pairs,
    read_svg,
    text_boxes,
    to_flat,
)
from _fabmodels import made_with

MODELS = ["lamp", "fig9-2", "fig21"]
JOININGS = ["tabs", "zipper", "holes"]


@pytest.mark.parametrize("joining", JOININGS)
@pytest.mark.parametrize("model", MODELS)
def test_svg_runs_engrave_score_inner_cuts_then_outlines_for_every_part(model, joining):
    _, data, out, _ = made_with(model, joining=joining)
    elements = read_svg(out / "strips.svg")
    owner = assign_parts(elements)
    layers = [e[0] for e in elements]
    # glue tabs need no inner cuts (no gluing curve of these models carries three strips)
    assert set(layers) >= {"engrave", "cut", "score_valley"} and ("cut_inner" in layers) == (joining != "tabs")
    assert layer_order_violations(elements, owner) == 0
    # Every engraving, score and inner cut lies on a part.
    assert all(o >= 0 for (layer, kind, *_), o in zip(elements, owner, strict=True) if kind != "text")


def _dxf_elements(path):
    """DXF entities in file order as (layer, kind, sheet, data) like read_svg (one sheet: x offsets kept)."""
    out = []
    for e in ezdxf.readfile(path).modelspace():
        layer = e.dxf.layer.lower()
        if layer == "sheet":
            continue
        if e.dxftype() in ("LWPOLYLINE", "POLYLINE"):
            pts = e.get_points("xy") if e.dxftype() == "LWPOLYLINE" else [(v.x, v.y) for v in e.points()]
            P = np.array([p[:2] for p in pts])
            out.append((layer, "path", 0, (P, bool(e.closed if e.dxftype() == "LWPOLYLINE" else e.is_closed))))
        elif e.dxftype() == "CIRCLE":
            out.append((layer, "circle", 0, (e.dxf.center.x, e.dxf.center.y, e.dxf.radius)))
        elif e.dxftype() == "TEXT":
            p = e.dxf.align_point
            out.append((layer, "text", 0, (p.x, p.y, 0.0, 0.0, 0.0, e.dxf.text)))
    return out


@pytest.mark.parametrize("version", ["R2010", "R12"])
@pytest.mark.parametrize("joining", ["zipper", "holes"])
def test_dxf_entities_come_in_cutting_order_on_their_layers(joining, version):
    _, data, out, _ = made_with("lamp", joining=joining, dxf_version=version)
    elements = _dxf_elements(out / "strips.dxf")
    assert {e[0] for e in elements} == set(ORDER)
    owner = assign_parts(elements)
    assert layer_order_violations(elements, owner) == 0
    inner = [e for e in elements if e[0] == "cut_inner"]
    assert len(inner) > 50 and all(o >= 0 for e, o in zip(elements, owner, strict=True) if e[0] == "cut_inner")


@pytest.mark.parametrize("units", ["mm", "in"])
def test_r12_has_units_and_extents(units, tmp_path):
    extra = {"units": units, "dxf_version": "R12"}
    if units == "in":
        extra.update(tube_radius=0.5, sheet_width=24.0, sheet_height=16.0, margin=0.4, spacing=0.15, kerf=0.004,
                     label_height=0.16, min_label_height=0.04, tab_width=0.24, tick_length=0.08,
                     calibration_square=0.4, hole_diameter=0.04, hole_spacing=0.3, hole_inset=0.08,
                     splice_length=0.5)
    _, data, out, _ = made_with("lamp", joining="zipper", **extra)
    text = (out / "strips.dxf").read_text()
    assert "$INSUNITS" in text and "$MEASUREMENT" in text
    doc = ezdxf.readfile(out / "strips.dxf")
    assert doc.dxfversion == "AC1009"
    assert doc.header["$INSUNITS"] == (4 if units == "mm" else 1)
    assert doc.header["$MEASUREMENT"] == (1 if units == "mm" else 0)
    lo, hi = np.array(doc.header["$EXTMIN"])[:2], np.array(doc.header["$EXTMAX"])[:2]
    pts = np.concatenate([d[0] if kind == "path" else np.array([d[:2]]) for _, kind, _, d in
                          _dxf_elements(out / "strips.dxf")])
    assert (pts >= lo - 1e-6).all() and (pts <= hi + 1e-6).all()
    assert hi[0] - lo[0] >= data["drawings"][0].width


def _quad_normal(S3, s, j):
    a, b, c, d = S3[s, j, 0], S3[s, j, 1], S3[s, j + 1, 1], S3[s, j + 1, 0]
    n = np.cross(c - a, d - b)
    return n / np.linalg.norm(n)


def _folds_from_file(model, **extra):
    """Every straight score line of the SVG: (segment, ruling index r, layer), rulings matched to 1e-3."""
    opts, data, out, tubes = made_with(model, joining="tabs", **extra)
    elements = read_svg(out / "strips.svg")
    parts = match_segments(elements, data["segments"])
    owner = assign_parts(elements)
    found, edges = [], 0
    for (layer, _kind, _, d), o in zip(elements, owner, strict=True):
        if not layer.startswith("score") or o not in parts:
            continue
        seg = parts[o]
        P = to_flat(seg, d[0])
        R = seg.rulings
        err = np.minimum(np.abs(R - P[[0, -1]]).max(axis=(1, 2)), np.abs(R - P[[-1, 0]]).max(axis=(1, 2)))
        r = int(np.argmin(err))
        if len(P) == 2 and err[r] < 1e-3:
            found.append((seg, r, layer))
            continue
        # otherwise a tab's base: a run of one side's vertices along a glued edge
        on_side = [np.abs(R[:, side] - p).max(axis=1).min() < 1e-3 for side in (0, 1) for p in P[[0, -1]]]
        assert on_side[:2] == [True, True] or on_side[2:] == [True, True]
        edges += 1
    return opts, data, tubes, found, edges


def _fold(tubes, segments, seg, r, inside=True):
    """Fold angle (degrees) at ruling r and whether it is a valley seen from the tube's inside (or outside)."""
    S3 = tubes[seg.tube].strips()
    X = tubes[seg.tube].directrix
    if r < seg.num_quads:
        (s0, j0), (s1, j1) = (seg.quad_strip[r - 1], seg.quad_j[r - 1]), (seg.quad_strip[r], seg.quad_j[r])
    else:  # the end tab's base: the next part's first quad
        nxt = segments[seg.next]
        (s0, j0), (s1, j1) = (seg.quad_strip[-1], seg.quad_j[-1]), (nxt.quad_strip[0], nxt.quad_j[0])
    n0, n1 = _quad_normal(S3, s0, j0), _quad_normal(S3, s1, j1)
    angle = np.degrees(np.arccos(np.clip(n0 @ n1, -1, 1)))
    mid0 = S3[s0, j0:j0 + 2].reshape(-1, 3).mean(axis=0)
    if (n0 @ (X[j0] - mid0) < 0) == inside:
        n0 = -n0  # towards the directrix: the inside
    hinge = S3[s1, j1].mean(axis=0)
    rise = (S3[s1, j1 + 1].mean(axis=0) - hinge) @ n0
    return angle, rise > 0


@pytest.mark.parametrize("model", MODELS)
def test_scored_folds_bend_enough_are_apart_and_have_their_style(model):
    opts, data, tubes, found, edges = _folds_from_file(model)
    assert len(found) > 100 and edges > 10
    segs = data["segments"]
    by_seg: dict = {}
    for seg, r, layer in found:
        angle, valley = _fold(tubes, segs, seg, r)
        assert angle >= opts.min_fold_angle - 1e-9
        assert layer == ("score_valley" if valley else "score_mountain")
        by_seg.setdefault(id(seg), (seg, []))[1].append(r)
    assert {layer for *_, layer in found} == {"score_valley", "score_mountain"}
    dropped = 0
    for seg, rs in by_seg.values():
        R = seg.rulings
        lines = R[rs]
        for a in range(len(rs)):
            for b in range(a + 1, len(rs)):
                assert _dist(lines[a], lines[b]) >= 2 * opts.kerf - 1e-9
        # an unscored ruling bends under min_fold_angle or lies within two kerfs of a stronger scored one
        for r in set(range(1, seg.num_quads)) - set(rs):
            angle, _ = _fold(tubes, segs, seg, r)
            if angle >= opts.min_fold_angle:
                dropped += 1
                assert any(_dist(R[r], R[q]) < 2 * opts.kerf and _fold(tubes, segs, seg, q)[0] >= angle for q in rs)
    if model == "fig9-2":
        assert dropped > 0  # fold lines of the narrow parts closer than two kerfs


def _dist(p, q) -> float:
    from ctubes.fabrication.geometry import segments_cross

    if segments_cross(p[:1], p[1:], q[:1], q[1:]).any():
        return 0.0

    def ps(x, a, b):
        t = np.clip(np.dot(x - a, b - a) / max(np.dot(b - a, b - a), 1e-300), 0, 1)
        return float(np.linalg.norm(x - (a + t * (b - a))))

    return min(ps(p[0], *q), ps(p[1], *q), ps(q[0], *p), ps(q[1], *p))


def test_folds_under_the_minimum_are_left_unscored():
    opts, data, tubes, found, _ = _folds_from_file("lamp")
    segs = data["segments"]
    weak = sum(_fold(tubes, segs, seg, r)[0] < 1.0 for seg in segs if seg.kind == "strip"
               for r in range(1, seg.num_quads))
    assert weak > 0.05 * sum(seg.num_quads - 1 for seg in segs if seg.kind == "strip")
    _, _, _, all_found, _ = _folds_from_file("lamp", min_fold_angle=0.0, kerf=0.0)
    assert len(all_found) == sum(seg.num_quads - 1 + (seg.next >= 0) for seg in segs if seg.kind == "strip")
    assert len(found) < len(all_found) - weak + 1


def _drawn_face_is_inside(tubes, seg, elements, i) -> bool:
    """From the file: the part's first quad as drawn (counter-clockwise = seen from above) against its 3D normal."""
    P = to_flat(seg, elements[i][3][0])
    assert len(P)  # the outline is there
    R = seg.rulings
    a, b, c, d = R[0, 0], R[0, 1], R[1, 1], R[1, 0]
    d1, d2 = c - a, d - b
    up = d1[0] * d2[1] - d1[1] * d2[0]
    S3 = tubes[seg.tube].strips()
    s, j = seg.quad_strip[0], seg.quad_j[0]
    n = _quad_normal(S3, s, j) * np.sign(up)  # the normal of the face the viewer sees
    mid = S3[s, j:j + 2].reshape(-1, 3).mean(axis=0)
    return bool(n @ (tubes[seg.tube].directrix[j] - mid) > 0)


@pytest.mark.parametrize("side", ["inside", "outside"])
def test_labels_sit_on_the_chosen_face_with_a_side_mark(side):
    opts, data, out, tubes = made_with("lamp", joining="zipper", label_side=side)
    elements = read_svg(out / "strips.svg")
    parts = match_segments(elements, data["segments"])
    # The SVG keeps the plan's rotation: a placed part is the flat part turned, never mirrored.
    for i, seg in parts.items():
        assert _drawn_face_is_inside(tubes, seg, elements, i) == (side == "inside")
    mark = f"this side {'in' if side == 'inside' else 'out'}"
    marks = [d for _, kind, _, d in elements if kind == "text" and d[5] == mark]
    assert len(marks) >= 0.8 * len(parts)
    _, _, _, found, _ = _folds_from_file("lamp", label_side=side)
    for seg, r, layer in found[:200]:
        angle, valley = _fold(tubes, data["segments"], seg, r, inside=side == "inside")
        assert layer == ("score_valley" if valley else "score_mountain")


@pytest.mark.parametrize("joining", JOININGS)
@pytest.mark.parametrize("model", MODELS)
def test_labels_never_overlap(model, joining):
    _, data, out, _ = made_with(model, joining=joining)
    boxes = text_boxes(read_svg(out / "strips.svg"))
    assert len(boxes) > 50
    assert overlapping_pairs(boxes) == 0


def test_text_as_outlines():
    _, data, out, _ = made_with("lamp", joining="zipper", text_outlines=True)
    elements = read_svg(out / "strips.svg")
    assert not [e for e in elements if e[1] == "text"]
    glyphs = [d[0] for layer, kind, _, d in elements if layer == "engrave" and kind == "path" and d[1]]
    labels = sum(len(seg.labels) for seg in data["segments"])
    assert len(glyphs) > 2 * labels
    doc = ezdxf.readfile(out / "strips.dxf")
    assert not doc.modelspace().query("TEXT")
    # The glyphs stay inside their parts.
    # The glyphs stay inside their parts, but for the note next to each sheet's calibration square.
    parts = [MplPath(d[0]) for layer, kind, _, d in elements if layer == "cut"]
    opts = made_with("lamp", joining="zipper", text_outlines=True)[0]
    note = (opts.margin, opts.margin + opts.calibration_square)
    for g in glyphs:
        c = g.mean(axis=0)
        assert any(p.contains_point(c) for p in parts) or note[0] <= c[1] <= note[1]
