"""End-to-end fabrication: the files read back with an XML parser, ezdxf and the OBJ reader."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import ezdxf
import numpy as np
import pytest

import ctubes
from ctubes.errors import InvalidInputError
from ctubes.fabrication import FabricationOptions, fabricate
from ctubes.fabrication.geometry import points_in_polygon, polygon_area, segments_cross
from ctubes.fabrication.layout import plan
from ctubes.io.mesh import read_obj_groups

NS = {"svg": "http://www.w3.org/2000/svg"}
GOLDEN = Path(__file__).parent / "golden" / "fabrication"


@pytest.fixture(scope="module")
def trefoil():
    X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 121, closed=True)
    return ctubes.build_tube(X, ctubes.regular_polygon(3, 0.3))


OPTIONS = dict(tube_radius=25.0, sheet_width=400.0, sheet_height=300.0, joining="tabs", tick_every=4)


@pytest.fixture(scope="module")
def written(trefoil, tmp_path_factory):
    out = tmp_path_factory.mktemp("fab")
    opts = FabricationOptions(**OPTIONS)
    res = fabricate(trefoil, opts, out)
    return out, res, opts


def svg_path_points(d: str) -> np.ndarray:
    nums = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", d)]
    return np.array(nums).reshape(-1, 2)


def test_svg_units_layers_and_parts(written):
    out, res, opts = written
    root = ET.parse(out / "strips.svg").getroot()
    W, H = root.get("width"), root.get("height")
    assert W.endswith("mm") and H.endswith("mm")
    vb = [float(v) for v in root.get("viewBox").split()]
    assert vb[:2] == [0, 0] and vb[2] == pytest.approx(float(W[:-2])) and vb[3] == pytest.approx(float(H[:-2]))
    layers = {g.get("id"): g for g in root.findall("svg:g", NS)}
    assert {"cut", "cut_inner", "score_mountain", "score_valley", "engrave", "sheet"} <= set(layers)
    assert layers["cut"].get("stroke") == opts.cut_color
    for kind in ("score_mountain", "score_valley"):
        assert layers[kind].get("stroke") == opts.score_color and layers[kind].get("stroke-dasharray")
    assert layers["score_mountain"].get("stroke-dasharray") != layers["score_valley"].get("stroke-dasharray")
    assert layers["engrave"].get("stroke") == opts.engrave_color
    assert float(layers["cut"].get("stroke-width")) == pytest.approx(0.01)
    sheets = [(float(r.get("y")), float(r.get("width")), float(r.get("height")))
              for r in layers["sheet"].findall("svg:rect", NS)]
    assert len(sheets) == res.sheets
    cut_paths = layers["cut"].findall("svg:path", NS)
    assert all(p.get("d").strip().endswith("Z") for p in cut_paths)
    # One outline per part plus a calibration square per sheet.
    assert len(cut_paths) == res.segments + res.sheets
    polys = [svg_path_points(p.get("d")) for p in cut_paths]
    for P in polys:
        inside = [y0 + opts.margin - 1e-6 <= P[:, 1].min() and P[:, 1].max() <= y0 + h - opts.margin + 1e-6
                  for y0, w, h in sheets]
        assert sum(inside) == 1
        assert P[:, 0].min() >= opts.margin - 1e-6 and P[:, 0].max() <= sheets[0][1] - opts.margin + 1e-6
    # No two parts overlap: no edge crossings and no vertex of one inside another.
    for a in range(len(polys)):
        for b in range(a + 1, len(polys)):
            A, B = polys[a], polys[b]
            if (A.max(axis=0) < B.min(axis=0)).any() or (B.max(axis=0) < A.min(axis=0)).any():
                continue
            assert not segments_cross(A, np.roll(A, -1, axis=0), B, np.roll(B, -1, axis=0)).any()
            assert not points_in_polygon(A, B).any() and not points_in_polygon(B, A).any()
    texts = layers["engrave"].findall("svg:text", NS)
    assert len(texts) == res.labels + res.sheets
    # Every part label sits inside a part outline.
    part_texts = [t for t in texts if "square" not in t.text]
    for t in part_texts:
        p = np.array([[float(t.get("x")), float(t.get("y"))]])
        assert any(points_in_polygon(p, P)[0] for P in polys[: res.segments + res.sheets])


def test_labels_inside_outline_never_crossing_cuts(trefoil):
    opts = FabricationOptions(**{**OPTIONS, "joining": "holes"})
    data = plan(trefoil, opts)
    segments = data["segments"]
    assert sum(len(s.labels) for s in segments) == data["result"].labels > 3 * len(segments)
    for seg in segments:
        kinds = {lab.kind for lab in seg.labels}
        assert "id" in kinds and "neighbour" in kinds and "index" in kinds
        body, cut = seg.body, seg.outline
        holes = np.array(seg.holes).reshape(-1, 3)
        for lab in seg.labels:
            box = lab.box()
            assert points_in_polygon(box, body).all(), (seg.id, lab)
            assert not segments_cross(box, np.roll(box, -1, axis=0), cut, np.roll(cut, -1, axis=0)).any()
            if len(holes):
                c = box.mean(axis=0)
                half_diag = 0.5 * np.linalg.norm(box[2] - box[0])
                near = np.linalg.norm(holes[:, :2] - c, axis=1) < half_diag + holes[:, 2]
                for hx, hy, r in holes[near]:
                    # The hole's circle stays outside the box: sample it.
                    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
                    ring = np.c_[hx + r * np.cos(ang), hy + r * np.sin(ang)]
                    assert not points_in_polygon(ring, box).any()
        for line in seg.engrave:
            assert points_in_polygon(line, body).all()
    # Holes on both parts of a glued edge: the same count along each gluing curve.
    assert sum(len(s.holes) for s in segments) > 0


def test_neighbour_labels_name_the_glued_segment(trefoil):
    data = plan(trefoil, FabricationOptions(**OPTIONS))
    segments = data["segments"]
    count = 0
    for seg in segments:
        glued_to = {segments[k].id for side in (0, 1) for k in seg.neighbours[side] if k >= 0}
        for lab in seg.labels:
            if lab.kind == "neighbour":
                assert lab.text.removeprefix("to ") in glued_to
                count += 1
    assert count >= len(segments)


def test_dxf_reads_back(written, tmp_path, trefoil):
    out, res, opts = written
    doc = ezdxf.readfile(out / "strips.dxf")
    assert doc.header["$INSUNITS"] == 4
    names = {layer.dxf.name for layer in doc.layers}
    assert {"CUT", "CUT_INNER", "SCORE_MOUNTAIN", "SCORE_VALLEY", "ENGRAVE"} <= names
    msp = doc.modelspace()
    cuts = msp.query("LWPOLYLINE[layer=='CUT']")
    assert len(cuts) == res.segments + res.sheets and all(e.closed for e in cuts)
    assert not msp.query("SPLINE")
    texts = msp.query("TEXT[layer=='ENGRAVE']")
    assert len(texts) == res.labels + res.sheets
    # Sheets lie side by side (SHEET layer); every outline inside one, clear of the margin; no two overlap.
    sheets = [np.array(e.get_points("xy")) for e in msp.query("LWPOLYLINE[layer=='SHEET']")]
    assert len(sheets) == res.sheets
    polys = [np.array(e.get_points("xy")) for e in cuts]
    for P in polys:
        inside = [(P.min(axis=0) >= S.min(axis=0) + opts.margin - 1e-6).all()
                  and (P.max(axis=0) <= S.max(axis=0) - opts.margin + 1e-6).all() for S in sheets]
        assert sum(inside) == 1
    for a in range(len(polys)):
        for b in range(a + 1, len(polys)):
            A, B = polys[a], polys[b]
            if (A.max(axis=0) < B.min(axis=0)).any() or (B.max(axis=0) < A.min(axis=0)).any():
                continue
            assert not segments_cross(A, np.roll(A, -1, axis=0), B, np.roll(B, -1, axis=0)).any()
    for t in texts:
        p = [[t.dxf.align_point.x, t.dxf.align_point.y]]
        assert any(points_in_polygon(p, P)[0] for P in polys) or "square" in t.dxf.text
    assert len(msp.query("LWPOLYLINE[layer=='SCORE_MOUNTAIN' | layer=='SCORE_VALLEY']")) > 0
    # The older R12 format: closed POLYLINE entities.
    # (Counted against its own result: the module's fixture may have nested with another engine than this call.)
    res12 = fabricate(trefoil, FabricationOptions(**{**OPTIONS, "dxf_version": "R12", "formats": ("dxf",)}), tmp_path)
    old = ezdxf.readfile(tmp_path / "strips.dxf")
    assert old.dxfversion == "AC1009"
    polys = old.modelspace().query("POLYLINE[layer=='CUT']")
    assert len(polys) == res12.segments + res12.sheets and all(p.is_closed for p in polys)


def test_pdf_overview_then_sheets_tiled_on_a4_at_true_size(written):
    from ctubes.fabrication.printing import tile_grid

    out, res, opts = written
    data = (out / "strips.pdf").read_bytes()
    assert data.startswith(b"%PDF")
    tiles = tile_grid(opts.sheet_width, opts.sheet_height, "A4")
    assert tiles[1] * tiles[2] > 1  # a 400 x 300 mm sheet does not fit one A4 page
    assert len(re.findall(rb"/Type /Page\b", data)) == 1 + res.sheets * tiles[1] * tiles[2]
    boxes = {tuple(round(float(v), 1) for v in m) for m in re.findall(rb"/MediaBox \[\s*0 0 ([\d.]+) ([\d.]+)", data)}
    a4 = (round(210 / 25.4 * 72, 1), round(297 / 25.4 * 72, 1))
    assert boxes <= {a4, a4[::-1]}
    assert (out / "strips.png").read_bytes()[:4] == b"\x89PNG"


def test_pdf_pages_carry_number_check_square_and_overview(written):
    pypdf = pytest.importorskip("pypdf")
    out, res, _ = written
    reader = pypdf.PdfReader(out / "strips.pdf")
    n = len(reader.pages)
    first = reader.pages[0].extract_text()
    assert f"{res.sheets} sheet(s)" in first and "Assembly order" in first
    assert all(pid in first for parts in res.sheet_parts for pid in parts)
    for k, page in enumerate(reader.pages, start=1):
        text = page.extract_text()
        assert f"page {k} of {n}" in text and "10 x 10 mm" in text


def test_pdf_one_page_per_sheet_at_sheet_size(trefoil, tmp_path):
    opts = FabricationOptions(**{**OPTIONS, "print_page": "sheet", "formats": ("pdf",)})
    res = fabricate(trefoil, opts, tmp_path)
    data = (tmp_path / "strips.pdf").read_bytes()
    assert len(re.findall(rb"/Type /Page\b", data)) == 1 + res.sheets
    box = re.findall(rb"/MediaBox \[\s*0 0 ([\d.]+) ([\d.]+)", data)[-1]
    assert float(box[0]) == pytest.approx(opts.sheet_width / 25.4 * 72, abs=0.1)
    assert float(box[1]) == pytest.approx(opts.sheet_height / 25.4 * 72, abs=0.1)


def test_flat_obj_matches_3d_strips_quad_by_quad(written, trefoil, tmp_path):
    out, res, opts = written
    ctubes.io.write_obj(tmp_path / "tube.obj", trefoil)
    P3, G3 = read_obj_groups(tmp_path / "tube.obj")
    P2, G2 = read_obj_groups(out / "strips_flat.obj")
    strips3 = [g for g in G3 if g.startswith("strip")]
    assert [g for g in G2 if g.startswith("strip")] == strips3
    assert np.all(P2[:, 2] == 0)
    for g in strips3:
        assert len(G2[g]) == len(G3[g])
        q3 = P3[np.array(G3[g])]
        q2 = P2[np.array(G2[g])]
        for a, b in [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)]:
            d3 = np.linalg.norm(q3[:, a] - q3[:, b], axis=1)
            d2 = np.linalg.norm(q2[:, a] - q2[:, b], axis=1)
            assert np.abs(d2 / d3 - 1).max() < 1e-9


def test_material_use_and_counts(written, trefoil):
    out, res, opts = written
    assert res.strips == 3 and res.segments >= 3 and res.sheets >= 1
    assert len(res.material_use) == res.sheets and all(0 < u < 1 for u in res.material_use)
    assert len(res.sheet_parts) == res.sheets and sum(map(len, res.sheet_parts)) == res.segments
    # Part area is the flat strip area (plus tabs): at least the 3D strip area in mm^2.
    S = trefoil.strips()
    q = np.stack([S[:, :-1, 0], S[:, :-1, 1], S[:, 1:, 1], S[:, 1:, 0]], axis=2).reshape(-1, 4, 3)
    area3d = 0.5 * np.linalg.norm(np.cross(q[:, 2] - q[:, 0], q[:, 3] - q[:, 1]), axis=1).sum() * res.scale**2
    sheet_area = opts.sheet_width * opts.sheet_height
    assert sum(res.material_use) * sheet_area >= area3d * (1 - 1e-6)
    per_sheet = {f"{kind}_sheet{k}" for kind in ("svg", "dxf") for k in range(1, res.sheets + 1)}
    assert set(res.files) == {"svg", "dxf", "pdf", "obj", "png", "supports", "assembly"} | (per_sheet if res.sheets > 1
                                                                                       else set())
    for k in range(1, res.sheets + 1 if res.sheets > 1 else 1):
        # One file per sheet, the sheet's parts and square only, no sheet border to cut by mistake.
        root = ET.parse(out / f"strips_sheet{k}.svg").getroot()
        assert {g.get("id") for g in root.findall("svg:g", NS)} == {"engrave", "score_mountain", "score_valley",
                                                                     "cut_inner", "cut"}
        cut = [g for g in root.findall("svg:g", NS) if g.get("id") == "cut"][0]
        assert len(cut.findall("svg:path", NS)) == len(res.sheet_parts[k - 1]) + 1
        doc = ezdxf.readfile(out / f"strips_sheet{k}.dxf")
        assert len(doc.modelspace().query("LWPOLYLINE[layer=='CUT']")) == len(res.sheet_parts[k - 1]) + 1
        assert not doc.modelspace().query("*[layer=='SHEET']")
    assert not list(out.glob(".*.tmp"))


def test_golden_geometry(trefoil):
    """Flat strip lengths and areas of the M = 121 trefoil M-tube at tube radius 25 mm."""
    data = plan(trefoil, FabricationOptions(**{**OPTIONS, "labels": False}))
    got = {"scale": data["result"].scale, "chains": data["result"].chains, "strip_area_mm2": [], "side_lengths_mm": []}
    for fc in data["flat_chains"]:
        R = fc.rulings(data["result"].scale)
        body = np.concatenate([R[:, 1], R[::-1, 0]])
        got["strip_area_mm2"].append(abs(polygon_area(body)))
        got["side_lengths_mm"].append([float(np.linalg.norm(np.diff(R[:, k], axis=0), axis=1).sum()) for k in (0, 1)])
    path = GOLDEN / "trefoil_m121.json"
    if not path.exists():  # pragma: no cover - written once, then kept
        path.write_text(json.dumps(got, indent=1))
    want = json.loads(path.read_text())
    assert got["chains"] == want["chains"]
    assert got["scale"] == pytest.approx(want["scale"], rel=1e-12)
    assert np.allclose(got["strip_area_mm2"], want["strip_area_mm2"], rtol=1e-9)
    assert np.allclose(got["side_lengths_mm"], want["side_lengths_mm"], rtol=1e-9)


def test_existing_output_replaced_atomically(trefoil, tmp_path):
    target = tmp_path / "strips.svg"
    target.write_text("old")
    fabricate(trefoil, FabricationOptions(**{**OPTIONS, "formats": ("svg",)}), tmp_path)
    assert target.read_text().startswith("<?xml")
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith("strips_sheet")) == ["strips.svg"]
    assert not list(tmp_path.glob(".*"))


def test_inches_and_options_validation(trefoil, tmp_path):
    res = fabricate(trefoil, FabricationOptions(units="in", scale=1.0, sheet_width=24, sheet_height=16, margin=0.4,
                                                spacing=0.15, kerf=0.006, label_height=0.16, min_label_height=0.04,
                                                tick_length=0.08, calibration_square=0.5, formats=("svg", "dxf")),
                    tmp_path)
    root = ET.parse(tmp_path / "strips.svg").getroot()
    assert root.get("width").endswith("in")
    assert ezdxf.readfile(tmp_path / "strips.dxf").header["$INSUNITS"] == 1
    assert res.units == "in"
    with pytest.raises(InvalidInputError, match="fabrication.rotation"):
        FabricationOptions(rotation="sideways")
    with pytest.raises(InvalidInputError, match="fabrication.sheet_width"):
        FabricationOptions(sheet_width=-1)
    with pytest.raises(InvalidInputError, match="unknown option"):
        FabricationOptions.from_dict({"sheet_widht": 3})
    doc = FabricationOptions.FIELDS
    assert all(v["doc"] for v in doc.values()) and doc["kerf"]["unit"] == "units"


def test_stitching_holes_match_across_glued_edges(trefoil):
    data = plan(trefoil, FabricationOptions(**{**OPTIONS, "joining": "holes"}))
    from collections import Counter

    keys = Counter(k for s in data["segments"] for k in s.hole_keys)
    # Both parts of a glued edge carry the same holes, also next to segment ends.
    assert len(keys) > 50 and set(keys.values()) == {2}


def test_lamp_one_strip_seven_segments(tmp_path):
    from ctubes.fabrication.samples import closing_trefoil

    tube = closing_trefoil(M=121)
    res = fabricate(tube, FabricationOptions(tube_radius=15.0, joining="tabs", segments=7,
                                             formats=("svg", "obj")), tmp_path)
    assert res.shift == 2 and res.strips == 3 and res.chains == 1 and res.segments == 7
    data = plan(tube, FabricationOptions(tube_radius=15.0, joining="tabs", segments=7))
    segs = data["segments"]
    # The one chain goes round three times: 3 (M - 1) quads, covered once by the 7 segments in order.
    assert [s.q0 for s in segs][1:] == [s.q1 for s in segs][:-1] and segs[-1].q1 == 3 * 120
    lengths = [float(np.linalg.norm(np.diff(s.rulings.mean(axis=1), axis=0), axis=1).sum()) for s in segs]
    assert max(lengths) / min(lengths) < 1.1
    # Glued to itself: every neighbour label names one of the seven segments of chain A.
    for s in segs:
        for lab in s.labels:
            if lab.kind == "neighbour":
                assert lab.text.removeprefix("to ").startswith("A")
    P2, G2 = read_obj_groups(tmp_path / "strips_flat.obj")
    assert [g for g in G2] == ["strip_0", "strip_1", "strip_2"]


def test_grain_rotation_keeps_strips_along_x(trefoil):
    data = plan(trefoil, FabricationOptions(**{**OPTIONS, "rotation": "grain"}))
    for seg in data["segments"]:
        a = (seg.chord_angle() + seg.angle) % np.pi
        assert min(a, np.pi - a) < 1e-9


def test_outline_offset_grows_parts(trefoil):
    opts = FabricationOptions(**{**OPTIONS, "joining": "none", "end_joint": "none", "outline_offset": 0.5,
                                 "kerf_compensation": True})
    d = 0.5 + 0.5 * opts.kerf
    for seg in plan(trefoil, opts)["segments"]:
        body = seg.body
        perimeter = np.linalg.norm(np.diff(np.r_[body, body[:1]], axis=0), axis=1).sum()
        extra = abs(polygon_area(seg.outline)) - abs(polygon_area(body))
        assert extra == pytest.approx(d * perimeter, rel=0.05)
        # Every body vertex lies inside the grown outline.
        assert points_in_polygon(body, seg.outline).all()


def test_zipper_tabs_and_slits(trefoil, tmp_path):
    opts = FabricationOptions(**{**OPTIONS, "joining": "zipper"})
    data = plan(trefoil, opts)
    segs = data["segments"]
    slits = [sl for s in segs for sl in s.slits]
    tabs = sum(len(f) > 2 for s in segs for f in s.folds)  # a tab's base is a fold line along the edge
    assert len(slits) > 10 and len(slits) == tabs  # every tab has its slit (tests/test_fabrication_joints.py)
    for s in segs:
        cuts = np.array(s.slits).reshape(-1, 2, 2)
        for sl in cuts:
            assert points_in_polygon(sl, s.body).all()
        for lab in s.labels:
            box = lab.box()
            if len(cuts):
                assert not segments_cross(box, np.roll(box, -1, axis=0), cuts[:, 0], cuts[:, 1]).any()
    res = fabricate(trefoil, FabricationOptions(**{**OPTIONS, "joining": "zipper", "formats": ("svg", "dxf")}),
                    tmp_path)
    root = ET.parse(tmp_path / "strips.svg").getroot()
    cut = [g for g in root.findall("svg:g", NS) if g.get("id") == "cut_inner"][0]
    open_paths = [p for p in cut.findall("svg:path", NS) if not p.get("d").strip().endswith("Z")]
    assert len(open_paths) == len(slits)
    msp = ezdxf.readfile(tmp_path / "strips.dxf").modelspace()
    assert len([e for e in msp.query("LWPOLYLINE[layer=='CUT_INNER']") if not e.closed]) == len(slits)
    assert res.segments == len(segs)


def test_self_overlap_reported_and_split(trefoil, written):
    from ctubes.core.unroll import unrolled_quads
    from ctubes.fabrication.overlap import self_overlaps

    out, res, opts = written
    json.dumps(res.to_dict())  # the summary is JSON-able
    data = plan(trefoil, FabricationOptions(**OPTIONS))
    overlaps = data["result"].overlaps
    # The open-seam trefoil M-tube's strips overlap themselves once flat (Fig. 9, left).
    assert overlaps and all(o["split"] for o in overlaps)
    for o in overlaps:
        (s0, j0), (s1, j1) = o["at"]
        assert s0 == s1 and abs(j1 - j0) >= 2
    for seg in data["segments"]:
        R = seg.rulings
        quads = unrolled_quads(R[:-1], R[1:])
        assert not len(self_overlaps(quads)), seg.id
    kept = plan(trefoil, FabricationOptions(**{**OPTIONS, "split_overlaps": False}))["result"]
    assert kept.overlaps and not any(o["split"] for o in kept.overlaps)
    assert any("self-overlap" in w for w in kept.warnings)


def test_strips_png_is_bounded_in_pixels_whatever_the_units(trefoil, monkeypatch):
    """Sheets in inches (a 400 x 300 in sheet at 60 dpi would be 430 megapixels; the lamp in inches, 6 GB) still
    give a picture of at most 16 million pixels."""
    import io

    from PIL import Image

    from ctubes.fabrication import pdf
    from ctubes.fabrication.layout import plan

    opts = FabricationOptions(**{**OPTIONS, "nesting": "raster"})
    drawings = plan(trefoil, opts)["drawings"]
    colors = {"cut": opts.cut_color, "cut_inner": opts.inner_cut_color, "score": opts.score_color,
              "engrave": opts.engrave_color}
    monkeypatch.setattr(pdf, "MAX_PNG_PIXELS", 400_000)  # the rule, at a size that draws quickly
    data = pdf.png_bytes(drawings, colors, mm_per_unit=25.4)  # model units in inches
    with Image.open(io.BytesIO(data)) as im:
        assert im.size[0] * im.size[1] <= pdf.MAX_PNG_PIXELS * 1.01


def test_a_sheet_caption_of_many_parts_wraps_to_its_thumbnail_and_stops_above_the_next(tmp_path):
    """A sheet of 60 parts: its caption on the overview page was one line, longer than three thumbnails side by side
    (found on a (2, 5) torus knot of 65 segments on 3 sheets). It wraps to the thumbnail's width and ends in "..."
    before the row below."""
    pypdf = pytest.importorskip("pypdf")
    from fpdf import FPDF

    from ctubes.fabrication.printing import _caption

    pdf = FPDF(unit="mm")
    pdf.add_page()
    pdf.set_font("Helvetica", size=7)
    text = "sheet 1: " + ", ".join(f"A{k}" for k in range(1, 61))
    x, y, width, bottom = 20.0, 50.0, 80.0, 60.0
    assert pdf.get_string_width(text) > 3 * width
    _caption(pdf, text, x, y, width, bottom)
    pdf.output(str(tmp_path / "c.pdf"))
    lines = []
    pypdf.PdfReader(tmp_path / "c.pdf").pages[0].extract_text(
        visitor_text=lambda t, cm, tm, font, size: lines.append((t.strip(), tm[5])) if t.strip() else None)
    assert 2 <= len(lines) <= int((bottom - y) // 3.0)
    assert lines[0][0].startswith("sheet 1: A1, A2") and lines[-1][0].endswith("...")
    assert all(pdf.get_string_width(t) <= width for t, _ in lines)
    assert all(297.0 - ty / 72 * 25.4 <= bottom for _, ty in lines)  # baselines above the next row (y down, mm)
