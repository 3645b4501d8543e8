"""DXF output with ezdxf: closed polylines (no splines), one layer per operation in cutting order, units set."""

from __future__ import annotations

import contextlib
import io
import re

import ezdxf
import numpy as np
from ezdxf.enums import TextEntityAlignment

from ctubes.fabrication.drawing import LAYERS, hex_to_rgb, is_closed, layer_color, upright
from ctubes.io.atomic import atomic_write_bytes

__all__ = ["CAP_HEIGHT", "dxf_document", "dxf_text", "INSUNITS", "LINETYPES", "nearest_aci", "WIDTH_FACTOR",
           "write_dxf"]

#: ``$INSUNITS`` codes.
INSUNITS = {"mm": 4, "in": 1}
#: DXF text height is the capital height; this ratio keeps the glyphs inside the em box the labels were fitted to.
CAP_HEIGHT = 0.7
#: Horizontal scale of TEXT entities, so a character's advance stays within the label box.
WIDTH_FACTOR = 0.8
#: Linetypes of the score layers: valleys dashed, mountains dash-dotted (as in paper craft).
LINETYPES = {"score_valley": "DASHED", "score_mountain": "DASHDOT"}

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

    Layers ``ENGRAVE``, ``SCORE_MOUNTAIN`` (linetype DASHDOT), ``SCORE_VALLEY`` (DASHED),
    ``CUT_INNER`` (slits, holes), ``CUT`` (outlines) and ``SHEET`` (sheet borders, not to be
    cut); on every sheet the entities come in that order. Outlines are closed LWPOLYLINEs, or
    closed POLYLINEs in R12. ``$EXTMIN``/``$EXTMAX`` bound the drawing.
    """
    with _fixed_metadata():  # ezdxf stamps the creation time into a new document
        doc = ezdxf.new("R12" if version == "R12" else "R2010", setup=True)
    if version != "R12":
        doc.header["$INSUNITS"] = INSUNITS[units]
        doc.header["$MEASUREMENT"] = 1 if units == "mm" else 0
    else:  # written by dxf_text: ezdxf leaves them out of R12 (and warns about them)
        for name in ("$INSUNITS", "$MEASUREMENT"):
            if name in doc.header:
                del doc.header[name]
    for name in LAYERS:
        attrs = {"color": nearest_aci(layer_color(colors, name))}
        if name in LINETYPES:
            attrs["linetype"] = LINETYPES[name]
        doc.layers.add(name.upper(), **attrs)
    doc.layers.add("SHEET", color=8)
    msp = doc.modelspace()
    r12 = version == "R12"
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    x0 = 0.0

    def poly(P, layer, closed):
        P = np.asarray(P, dtype=float)
        if closed and is_closed(P):
            P = P[:-1]
        pts = [(float(x + x0), float(y)) for x, y in P]
        if r12:
            msp.add_polyline2d(pts, close=closed, dxfattribs={"layer": layer})
        else:
            msp.add_lwpolyline(pts, close=closed, dxfattribs={"layer": layer})

    for s in sheets:
        if borders:
            poly([(0, 0), (s.width, 0), (s.width, s.height), (0, s.height)], "SHEET", True)
        for t in s.texts:
            e = msp.add_text(t.text, height=CAP_HEIGHT * t.height, rotation=upright(t.angle_deg),
                             dxfattribs={"layer": "ENGRAVE", "width": WIDTH_FACTOR, "style": "Standard"})
            e.set_placement((t.x + x0, t.y), align=TextEntityAlignment.MIDDLE_CENTER)
        for P in s.engrave:
            poly(P, "ENGRAVE", is_closed(P))
        kinds = list(s.score_kinds) + ["valley"] * (len(s.score) - len(s.score_kinds))
        for P, kind in zip(s.score, kinds, strict=True):
            poly(P, f"SCORE_{kind.upper()}", False)
        for P in s.cut_lines:
            poly(P, "CUT_INNER", is_closed(P))
        for x, y, r in s.circles:
            msp.add_circle((x + x0, y), r, dxfattribs={"layer": "CUT_INNER"})
        for P in s.outlines:
            poly(P, "CUT", True)
        lo = np.minimum(lo, [x0, 0.0])
        hi = np.maximum(hi, [x0 + s.width, s.height])
        x0 += s.width + gap
    if np.isfinite(lo).all():
        doc.header["$EXTMIN"] = (float(lo[0]), float(lo[1]), 0.0)
        doc.header["$EXTMAX"] = (float(hi[0]), float(hi[1]), 0.0)
        doc.ctubes_extents = (lo, hi)  # ezdxf resets the two on writing: dxf_text puts them back
    return doc


def dxf_text(doc, units: str) -> str:
    """The DXF file's text. ezdxf leaves ``$INSUNITS`` and ``$MEASUREMENT`` out of R12 files (AutoCAD R12 had
    neither), but cutter software reads them from any version: they are written into the header here. The same
    document gives the same bytes (no creation dates, GUIDs or times)."""
    stream = io.StringIO()
    _classes_in_sorted_order(doc)
    with _fixed_metadata():
        doc.write(stream)
    text = stream.getvalue()
    extents = getattr(doc, "ctubes_extents", None)
    if extents is not None:  # ezdxf resets $EXTMIN/$EXTMAX on writing
        for name, (x, y) in zip(("$EXTMIN", "$EXTMAX"), extents, strict=True):
            text = re.sub(rf"(  9\n\{name}\n 10\n)[^\n]*\n 20\n[^\n]*\n 30\n[^\n]*\n",
                          rf"\g<1>{x:.6f}\n 20\n{y:.6f}\n 30\n0.0\n", text, count=1)
    if doc.dxfversion == "AC1009" and "$INSUNITS" not in text:
        extra = (f"  9\n$INSUNITS\n 70\n{INSUNITS[units]:6d}\n  9\n$MEASUREMENT\n 70\n"
                 f"{1 if units == 'mm' else 0:6d}\n")
        head = text.index("ENDSEC")  # the HEADER section comes first
        cut = text.rindex("  0\n", 0, head)
        text = text[:cut] + extra + text[cut:]
    return text


def write_dxf(path, sheets, units: str, colors: dict, version: str = "R2010", borders: bool = True) -> None:
    """Write :func:`dxf_document` atomically."""
    doc = dxf_document(sheets, units, colors, version, borders=borders)
    atomic_write_bytes(path, dxf_text(doc, units).encode(doc.output_encoding, errors="replace"))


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


def _classes_in_sorted_order(doc) -> None:
    """Register the CLASS entries before ezdxf does: it adds one per entity type in use by iterating a set, whose
    order changes with the hash seed of the process (LAYOUT and ACDBPLACEHOLDER swapped places)."""
    from ezdxf.sections.classes import REQ_R2004, REQUIRED_CLASSES

    if doc.dxfversion <= "AC1009":  # R12 has no CLASSES section
        return
    for name in REQUIRED_CLASSES.get(doc.dxfversion, REQ_R2004):
        doc.classes.add_class(name)
    for name in sorted(doc.entitydb.dxf_types_in_use()):
        doc.classes.add_class(name)
