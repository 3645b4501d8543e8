"""strips.dxf's entities are written by ctubes, not by ezdxf's generic export: the file must be the one ezdxf
writes for the same document, byte for byte (handles, tags, float digits, optional tags left out)."""

from __future__ import annotations

import numpy as np
import pytest

import ctubes
from ctubes.fabrication import FabricationOptions, plan
from ctubes.fabrication.drawing import Text
from ctubes.fabrication.dxf import dxf_document, dxf_text, write_dxf
from ctubes.optimize.params import TubeParams


@pytest.fixture(scope="module")
def drawings():
    tube = TubeParams.from_curve("trefoil", 12, 61, ctubes.regular_polygon(3, 0.3)).tube()
    opts = FabricationOptions(tube_radius=15, joining="tabs", formats=(), nesting="raster", sheet_width=300.0,
                              sheet_height=200.0)
    colors = {"cut": opts.cut_color, "cut_inner": opts.inner_cut_color, "score": opts.score_color,
              "engrave": opts.engrave_color}
    sheets = plan(tube, opts)["drawings"]
    # what this design lacks: a hole (radius a numpy float), an unturned label, a closed inner cut
    sheets[0].circles.append((10.0, 12.0, np.float64(1.5)))
    sheets[0].texts.append(Text("A0 <-", 30.0, 40.0, 0.0, 2.0, "note"))
    sheets[0].cut_lines.append(np.array([[5.0, 5.0], [8.0, 5.0], [8.0, 7.0], [5.0, 5.0]]))
    return sheets, colors


@pytest.mark.parametrize("which", ["all", "first", "last"])
def test_the_dxf_is_what_ezdxf_writes(drawings, tmp_path, which):
    sheets, colors = drawings
    part = {"all": sheets, "first": sheets[:1], "last": sheets[-1:]}[which]
    borders = which == "all"
    doc = dxf_document(part, "mm", colors, "R2010", borders=borders)
    expected = dxf_text(doc, "mm").encode(doc.output_encoding)
    write_dxf(tmp_path / "s.dxf", part, "mm", colors, "R2010", borders=borders)
    assert (tmp_path / "s.dxf").read_bytes() == expected
    assert expected.count(b"\nLWPOLYLINE\n") > 10 and b"\nTEXT\n" in expected
    assert (b"\nCIRCLE\n" in expected) == (which != "last")
