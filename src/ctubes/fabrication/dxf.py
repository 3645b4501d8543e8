"""DXF output with ezdxf: closed polylines (no splines), one layer per operation, units set."""

from __future__ import annotations

import contextlib
import io

import ezdxf
from ezdxf.enums import TextEntityAlignment

from ctubes.fabrication.drawing import LAYERS, hex_to_rgb, upright
from ctubes.io.atomic import atomic_write_bytes

__all__ = ["CAP_HEIGHT", "dxf_document", "INSUNITS", "nearest_aci", "WIDTH_FACTOR", "write_dxf"]

#: ``$INSUNITS`` codes.
INSUNITS = {"mm": 4, "in": 1}
#: DXF text height is the capital height; this ratio keeps the glyphs inside the em box the labels were fitted to.
CAP_HEIGHT = 0.7
#: Horizontal scale of TEXT entities, so a character's advance stays within the label box.
WIDTH_FACTOR = 0.8

_ACI = {(255, 0, 0): 1, (255, 255, 0): 2, (0, 255, 0): 3, (0, 255, 255): 4, (0, 0, 255): 5, (255, 0, 255): 6,
        (0, 0, 0): 7, (255, 255, 255): 7, (128, 128, 128): 8}


def nearest_aci(color: str) -> int:
    """Nearest of the basic AutoCAD colour indices to ``#rrggbb``.

    >>> nearest_aci("#ff0000"), nearest_aci("#0000ff"), nearest_aci("#000000")
    (1, 5, 7)
    """
    r, g, b = hex_to_rgb(color)
    return min(_ACI.items(), key=lambda kv: sum((a - c) ** 2 for a, c in zip(kv[0], (r, g, b), strict=True)))[1]


def dxf_document(sheets, units: str, colors: dict, version: str = "R2010", gap: float = 20.0, borders: bool = True):
    """An ezdxf document of ``sheets`` laid side by side along x, ``gap`` apart.

    Layers ``CUT``, ``SCORE`` (linetype DASHED), ``ENGRAVE`` and ``SHEET`` (sheet borders,
    not to be cut). Outlines are closed LWPOLYLINEs, or closed POLYLINEs in R12.
    """
    doc = ezdxf.new("R12" if version == "R12" else "R2010", setup=True)
    doc.header["$INSUNITS"] = INSUNITS[units]
    doc.header["$MEASUREMENT"] = 1 if units == "mm" else 0
    for name in LAYERS:
        attrs = {"color": nearest_aci(colors[name])}
        if name == "score":
            attrs["linetype"] = "DASHED"
        doc.layers.add(name.upper(), **attrs)
    doc.layers.add("SHEET", color=8)
    msp = doc.modelspace()
    r12 = version == "R12"
    x0 = 0.0

    def poly(P, layer, closed):
        pts = [(float(x + x0), float(y)) for x, y in P]
        if r12:
            msp.add_polyline2d(pts, close=closed, dxfattribs={"layer": layer})
        else:
            msp.add_lwpolyline(pts, close=closed, dxfattribs={"layer": layer})

    for s in sheets:
        if borders:
            poly([(0, 0), (s.width, 0), (s.width, s.height), (0, s.height)], "SHEET", True)
        for P in s.outlines:
            poly(P, "CUT", True)
        for P in s.cut_lines:
            poly(P, "CUT", False)
        for x, y, r in s.circles:
            msp.add_circle((x + x0, y), r, dxfattribs={"layer": "CUT"})
        for P in s.score:
            poly(P, "SCORE", False)
        for P in s.engrave:
            poly(P, "ENGRAVE", False)
        for t in s.texts:
            e = msp.add_text(t.text, height=CAP_HEIGHT * t.height, rotation=upright(t.angle_deg),
                             dxfattribs={"layer": "ENGRAVE", "width": WIDTH_FACTOR, "style": "Standard"})
            e.set_placement((t.x + x0, t.y), align=TextEntityAlignment.MIDDLE_CENTER)
        x0 += s.width + gap
    return doc


def write_dxf(path, sheets, units: str, colors: dict, version: str = "R2010", borders: bool = True) -> None:
    """Write :func:`dxf_document` atomically; the same sheets give the same bytes (no dates, GUIDs or times)."""
    doc = dxf_document(sheets, units, colors, version, borders=borders)
    stream = io.StringIO()
    with _fixed_metadata():
        doc.write(stream)
    atomic_write_bytes(path, stream.getvalue().encode(doc.output_encoding, errors="replace"))


@contextlib.contextmanager
def _fixed_metadata():
    """ezdxf's own switch for reproducible files: fixed $TDCREATE/$TDUPDATE, GUIDs and marker string.

    It is a process-wide option, so it is set only around the write and put back afterwards.
    """
    before = ezdxf.options.write_fixed_meta_data_for_testing
    ezdxf.options.write_fixed_meta_data_for_testing = True
    try:
        yield
    finally:
        ezdxf.options.write_fixed_meta_data_for_testing = before
