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
    doc = _new_document(units, colors, version)
    msp = doc.modelspace()
    r12 = version == "R12"
    for kind, layer, args in _entities(sheets, gap, borders):
        if kind == "text":
            text, x, y, height, rotation = args
            e = msp.add_text(text, height=height, rotation=rotation,
                             dxfattribs={"layer": layer, "width": WIDTH_FACTOR, "style": "Standard"})
            e.set_placement((x, y), align=TextEntityAlignment.MIDDLE_CENTER)
        elif kind == "circle":
            x, y, r = args
            msp.add_circle((x, y), r, dxfattribs={"layer": layer})
        else:
            pts, closed = args
            if r12:
                msp.add_polyline2d(pts, close=closed, dxfattribs={"layer": layer})
            else:
                msp.add_lwpolyline(pts, close=closed, dxfattribs={"layer": layer})
    _set_extents(doc, sheets, gap)
    return doc


def _new_document(units: str, colors: dict, version: str):
    """An empty ezdxf document with the header and layers of :func:`dxf_document`."""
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
    return doc


def _entities(sheets, gap: float, borders: bool):
    """The entities of :func:`dxf_document` in file order: ``(kind, layer, args)`` with kind ``poly`` (points as
    float pairs, closed), ``text`` (text, x, y, height, rotation) or ``circle`` (x, y, r)."""
    x0 = 0.0

    def poly(P, layer, closed):
        P = np.asarray(P, dtype=float)
        if closed and is_closed(P):
            P = P[:-1]
        return "poly", layer, ([(float(x + x0), float(y)) for x, y in P], closed)

    for s in sheets:
        if borders:
            yield poly([(0, 0), (s.width, 0), (s.width, s.height), (0, s.height)], "SHEET", True)
        for t in s.texts:
            yield "text", "ENGRAVE", (t.text, t.x + x0, t.y, CAP_HEIGHT * t.height, upright(t.angle_deg))
        for P in s.engrave:
            yield poly(P, "ENGRAVE", is_closed(P))
        kinds = list(s.score_kinds) + ["valley"] * (len(s.score) - len(s.score_kinds))
        for P, kind in zip(s.score, kinds, strict=True):
            yield poly(P, f"SCORE_{kind.upper()}", False)
        for P in s.cut_lines:
            yield poly(P, "CUT_INNER", is_closed(P))
        for x, y, r in s.circles:
            yield "circle", "CUT_INNER", (x + x0, y, r)
        for P in s.outlines:
            yield poly(P, "CUT", True)
        x0 += s.width + gap


def _set_extents(doc, sheets, gap: float) -> None:
    """``$EXTMIN``/``$EXTMAX``: the sheets side by side, ``gap`` apart."""
    if not sheets:
        return
    x0, lo, hi = 0.0, (0.0, 0.0), (0.0, 0.0)
    for s in sheets:
        hi = (max(hi[0], x0 + s.width), max(hi[1], s.height))
        x0 += s.width + gap
    doc.header["$EXTMIN"] = (lo[0], lo[1], 0.0)
    doc.header["$EXTMAX"] = (hi[0], hi[1], 0.0)
    doc.ctubes_extents = (np.array(lo), np.array(hi))  # ezdxf resets the two on writing: dxf_text puts them back


def _entities_text(doc, sheets, gap: float, borders: bool) -> str:
    """The ENTITIES section's body as ezdxf writes it for R2000 and later (LWPOLYLINE, TEXT, CIRCLE), with the
    handles it would give, taken from the document's handle generator in the same order: the same bytes at a
    fraction of the cost (ezdxf's generic tag export is most of a DXF file's time)."""
    owner = doc.modelspace().layout_key
    handles = doc.entitydb.handles
    out = []
    for kind, layer, args in _entities(sheets, gap, borders):
        head = f"  5\n{handles.next()}\n330\n{owner}\n100\nAcDbEntity\n  8\n{layer}\n"
        if kind == "poly":
            pts, closed = args
            xy = "".join(f" 10\n{x}\n 20\n{y}\n" for x, y in pts)
            out.append(f"  0\nLWPOLYLINE\n{head}100\nAcDbPolyline\n 90\n{len(pts)}\n 70\n{int(bool(closed))}\n{xy}")
        elif kind == "text":
            text, x, y, height, rotation = args
            x, y, height, rotation = float(x), float(y), float(height), float(rotation)
            turn = f" 50\n{rotation}\n" if rotation != 0 else ""  # an optional tag at its default is left out
            out.append(f"  0\nTEXT\n{head}100\nAcDbText\n 10\n{x}\n 20\n{y}\n 30\n0.0\n 40\n{height}\n  1\n{text}\n"
                       f"{turn} 41\n{WIDTH_FACTOR}\n 72\n1\n 11\n{x}\n 21\n{y}\n 31\n0.0\n100\nAcDbText\n 73\n2\n")
        else:
            x, y, r = (float(v) for v in args)
            out.append(f"  0\nCIRCLE\n{head}100\nAcDbCircle\n 10\n{x}\n 20\n{y}\n 30\n0.0\n 40\n{r}\n")
    return "".join(out)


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


def write_dxf(path, sheets, units: str, colors: dict, version: str = "R2010", borders: bool = True,
              gap: float = 20.0) -> None:
    """Write :func:`dxf_document` atomically (R2000 and later: its entities written here, the same bytes)."""
    if version == "R12":
        doc = dxf_document(sheets, units, colors, version, gap=gap, borders=borders)
        text = dxf_text(doc, units)
    else:
        doc = _new_document(units, colors, version)
        _set_extents(doc, sheets, gap)
        body = _entities_text(doc, sheets, gap, borders)  # first: it takes the entities' handles
        text = dxf_text(doc, units)
        at = text.index("  2\nENTITIES\n") + len("  2\nENTITIES\n")
        text = text[:at] + body + text[at:]
    atomic_write_bytes(path, text.encode(doc.output_encoding, errors="replace"))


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
