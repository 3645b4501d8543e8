"""SVG output with the standard library: one layer (group) per operation, sizes in real units."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from ctubes.fabrication.drawing import LAYERS, SCORE_DASHES, SCORE_KINDS, is_closed, layer_color, score_lines, upright
from ctubes.io.atomic import atomic_write_bytes

__all__ = ["DASHES", "INKSCAPE_NS", "svg_document", "SVG_NS", "TEXT_ADVANCE", "write_svg"]

SVG_NS = "http://www.w3.org/2000/svg"
INKSCAPE_NS = "http://www.inkscape.org/namespaces/inkscape"
#: Rendered advance per character over the font size, forced with ``textLength`` so the text stays inside the
#: label box that :mod:`ctubes.fabrication.labels` checked (``CHAR_WIDTH`` per character).
TEXT_ADVANCE = 0.6
#: Dash patterns of the score layers in millimetres (:data:`ctubes.fabrication.drawing.SCORE_DASHES`).
DASHES = {f"score_{kind}": dashes for kind, dashes in SCORE_DASHES.items()}


def _fmt(v: float) -> str:
    return f"{v:.4f}".rstrip("0").rstrip(".")


def _layers(root, colors: dict, sw: str, mm_per_unit: float, borders: bool) -> dict:
    groups = {}
    for name in (("sheet",) if borders else ()) + LAYERS:
        attrs = {"id": name, f"{{{INKSCAPE_NS}}}groupmode": "layer", f"{{{INKSCAPE_NS}}}label": name.upper(),
                 "fill": "none", "stroke": layer_color(colors, name) if name != "sheet" else "#cccccc",
                 "stroke-width": sw}
        if name in DASHES:
            attrs["stroke-dasharray"] = " ".join(_fmt(d / mm_per_unit) for d in DASHES[name])
        groups[name] = ET.SubElement(root, f"{{{SVG_NS}}}g", attrs)
    return groups


def svg_document(sheets, units: str, colors: dict, stroke_width_mm: float, mm_per_unit: float,
                 gap: float = 20.0, borders: bool = True) -> bytes:
    """SVG bytes of ``sheets`` (SheetDrawing) stacked top to bottom, ``gap`` apart.

    ``width``/``height`` carry the unit (``mm`` or ``in``) and the ``viewBox`` is in the
    same unit, so one user unit is one millimetre (or inch). Layers are top-level groups
    in cutting order (:data:`ctubes.fabrication.drawing.LAYERS`: ``engrave``, ``score_mountain``,
    ``score_valley``, ``cut_inner``, ``cut``; Inkscape layers too) with their own stroke colour,
    hairline width and dash pattern; sheet borders (``borders``) go in a separate ``sheet`` group.
    """
    ET.register_namespace("", SVG_NS)
    ET.register_namespace("inkscape", INKSCAPE_NS)
    W = max(s.width for s in sheets)
    offsets, y = [], 0.0
    for s in sheets:
        offsets.append(y)
        y += s.height + gap
    H = y - gap
    root = ET.Element(f"{{{SVG_NS}}}svg", {"width": f"{_fmt(W)}{units}", "height": f"{_fmt(H)}{units}",
                                            "viewBox": f"0 0 {_fmt(W)} {_fmt(H)}", "version": "1.1"})
    ET.SubElement(root, f"{{{SVG_NS}}}title").text = "ctubes fabrication layout"
    groups = _layers(root, colors, _fmt(stroke_width_mm / mm_per_unit), mm_per_unit, borders)
    for s, top in zip(sheets, offsets, strict=True):
        _sheet(groups, s, top, colors, borders)
    return ET.tostring(root, xml_declaration=True, encoding="utf-8")


def _sheet(groups: dict, s, top: float, colors: dict, borders: bool) -> None:
    def Y(v):
        return top + s.height - v

    def path(group, P, closed, **attrs):
        d = "M " + " L ".join(f"{_fmt(x)} {_fmt(Y(y))}" for x, y in (P[:-1] if closed and is_closed(P) else P))
        ET.SubElement(groups[group], f"{{{SVG_NS}}}path", {"d": d + (" Z" if closed else ""), **attrs})

    if borders:
        ET.SubElement(groups["sheet"], f"{{{SVG_NS}}}rect", {
            "id": f"sheet{s.index + 1}", "x": "0", "y": _fmt(top), "width": _fmt(s.width), "height": _fmt(s.height)})
    for t in s.texts:
        a = upright(t.angle_deg)
        x, y_ = _fmt(t.x), _fmt(Y(t.y))
        el = ET.SubElement(groups["engrave"], f"{{{SVG_NS}}}text", {
            "x": x, "y": y_, "font-size": _fmt(t.height), "font-family": "monospace",
            "text-anchor": "middle", "dominant-baseline": "central", "stroke": "none",
            "fill": layer_color(colors, "engrave"), "transform": f"rotate({_fmt(-a)} {x} {y_})",
            "textLength": _fmt(TEXT_ADVANCE * t.height * len(t.text)), "lengthAdjust": "spacingAndGlyphs"})
        el.text = t.text
    for P in s.engrave:
        path("engrave", P, is_closed(P))
    for kind in SCORE_KINDS:
        for P in score_lines(s, kind):
            path(f"score_{kind}", P, False)
    for P in s.cut_lines:
        path("cut_inner", P, is_closed(P))
    for x, y_, r in s.circles:
        ET.SubElement(groups["cut_inner"], f"{{{SVG_NS}}}circle", {"cx": _fmt(x), "cy": _fmt(Y(y_)), "r": _fmt(r)})
    for k, P in enumerate(s.outlines):
        path("cut", P, True, id=f"s{s.index + 1}-cut{k}")


def write_svg(path, sheets, units: str, colors: dict, stroke_width_mm: float, mm_per_unit: float,
              borders: bool = True) -> None:
    """Write :func:`svg_document` atomically."""
    atomic_write_bytes(path, svg_document(sheets, units, colors, stroke_width_mm, mm_per_unit, borders=borders))
