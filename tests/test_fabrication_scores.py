"""Mountain and valley folds drawn distinctly, and alike, in every sheet format (issue 12, "Folds").

The SVG puts each kind on its own layer (``score_mountain``, ``score_valley``); the DXF, the PDF,
the PNG and the Rhino file must hold the same number of fold lines of each kind, in a style of
their own (a dash pattern or a layer each), with a legend on the PDF's overview page and the PNG.
"""

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import ctubes
from ctubes.fabrication import FabricationOptions, plan
from ctubes.fabrication.drawing import SCORE_DASHES, SCORE_KINDS, SCORE_LABELS
from ctubes.optimize.params import TubeParams

NS = {"svg": "http://www.w3.org/2000/svg"}


@pytest.fixture(scope="module")
def sheets():
    tube = TubeParams.from_curve("trefoil", 12, 61, ctubes.regular_polygon(3, 0.3)).tube()
    opts = FabricationOptions(tube_radius=15, joining="tabs", formats=(), nesting="raster")
    colors = {"cut": opts.cut_color, "cut_inner": opts.inner_cut_color, "score": opts.score_color,
              "engrave": opts.engrave_color}
    return tube, plan(tube, opts)["drawings"], colors


@pytest.fixture(scope="module")
def svg_counts(sheets):
    from ctubes.fabrication.svg import svg_document

    _, drawings, colors = sheets
    root = ET.fromstring(svg_document(drawings, "mm", colors, 0.1, 1.0))
    groups = {g.get("id"): g for g in root.findall("svg:g", NS)}
    counts = {kind: len(groups[f"score_{kind}"].findall("svg:path", NS)) for kind in SCORE_KINDS}
    # Both kinds occur, so that agreeing counts say something.
    assert all(counts.values()) and sum(counts.values()) == sum(len(d.score) for d in drawings)
    assert groups["score_mountain"].get("stroke-dasharray") != groups["score_valley"].get("stroke-dasharray")
    return counts


def test_dxf_has_the_svg_folds_on_a_layer_each(sheets, svg_counts):
    from ctubes.fabrication.dxf import dxf_document

    _, drawings, colors = sheets
    doc = dxf_document(drawings, "mm", colors)
    msp = doc.modelspace()
    assert {kind: len(msp.query(f"LWPOLYLINE[layer=='SCORE_{kind.upper()}']")) for kind in SCORE_KINDS} == svg_counts
    assert doc.layers.get("SCORE_MOUNTAIN").dxf.linetype != doc.layers.get("SCORE_VALLEY").dxf.linetype


def _pdf_folds(content: bytes) -> dict:
    """Fold lines (sub-paths) of each kind in a page's content stream, told apart by their dash arrays."""
    kind_of = {tuple(d): kind for kind, d in SCORE_DASHES.items()}
    out = dict.fromkeys(SCORE_KINDS, 0)
    for dashes, ops in re.findall(rb"\[([0-9. ]+)\] 0 d (.*?) S\b", content, flags=re.S):
        kind = kind_of.get(tuple(float(x) for x in dashes.split()))
        if kind is not None:
            out[kind] += len(re.findall(rb" m\b", b" " + ops))
    return out


def test_pdf_has_the_svg_folds_in_their_dash_patterns_and_a_legend(sheets, svg_counts):
    import io

    from pypdf import PdfReader

    from ctubes.fabrication.printing import pdf_document

    _, drawings, colors = sheets
    reader = PdfReader(io.BytesIO(pdf_document(drawings, colors, 1.0, page="sheet")))
    pages = [_pdf_folds(p.get_contents().get_data()) for p in reader.pages]
    assert pages[0] == dict.fromkeys(SCORE_KINDS, 1)  # the overview page's legend: one line of each
    text = reader.pages[0].extract_text()
    assert all(SCORE_LABELS[kind] in text for kind in SCORE_KINDS)
    assert {kind: sum(p[kind] for p in pages[1:]) for kind in SCORE_KINDS} == svg_counts


def test_png_has_the_svg_folds_dashed_apart_and_a_legend(sheets, svg_counts):
    from ctubes.fabrication.pdf import png_figure

    _, drawings, colors = sheets
    fig, _ = png_figure(drawings, colors, 1.0, dpi=10)
    found = {kind: [] for kind in SCORE_KINDS}
    for c in fig.axes[0].collections:
        if (c.get_gid() or "").startswith("score_"):
            found[c.get_gid().removeprefix("score_")].append(c)
    assert {kind: sum(len(c.get_segments()) for c in cs) for kind, cs in found.items()} == svg_counts
    dashes = {kind: {tuple(np.round(c.get_linestyle()[0][1], 6)) for c in cs} for kind, cs in found.items()}
    assert all(len(d) == 1 for d in dashes.values()) and dashes["mountain"] != dashes["valley"]
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [SCORE_LABELS[kind] for kind in SCORE_KINDS]


def test_3dm_has_the_svg_folds_on_a_layer_each(sheets, svg_counts, tmp_path):
    rhino3dm = pytest.importorskip("rhino3dm")
    from ctubes.io.rhino import write_3dm

    tube, drawings, _ = sheets
    write_3dm(tmp_path / "t.3dm", tube, sheets=drawings)
    model = rhino3dm.File3dm.Read(str(tmp_path / "t.3dm"))
    names = {k: layer.FullPath for k, layer in enumerate(model.Layers)}
    on = [names[o.Attributes.LayerIndex] for o in model.Objects]
    assert {kind: on.count(f"flat::score::{kind}") for kind in SCORE_KINDS} == svg_counts
    assert "flat::score" not in on
