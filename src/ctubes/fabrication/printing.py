"""strips.pdf through fpdf2: an overview page, then every sheet tiled onto A4 or Letter pages at 1:1.

Home printers take A4 or Letter, not a 600 x 400 mm laser bed, so each sheet is cut into tiles of
the printable area that overlap by :data:`OVERLAP` mm; every tile page carries its sheet's drawing
clipped to the tile, dashed lines where the neighbouring tiles begin (align and tape there), corner
marks, its page number and tile name, and a 1:1 check square (print at 100 %, "actual size", and the
square measures :data:`CHECK_MM` mm). The first page shows a thumbnail of every sheet with its tile
grid, the parts on each sheet and an assembly order. ``page="sheet"`` instead prints one page per
sheet at the sheet's own size (for a plotter or a print shop), after the same overview page.

fpdf2 (LGPL-3.0) is a maintained pure-Python PDF library; ctubes only calls it, which the LGPL allows
from MIT-licensed code without changing the licence.
"""

from __future__ import annotations

import math
import re
from datetime import UTC, datetime

import numpy as np
from fpdf import FPDF

from ctubes.fabrication.drawing import (
    SCORE_DASHES,
    SCORE_KINDS,
    SCORE_LABELS,
    hex_to_rgb,
    layer_color,
    score_lines,
    upright,
)

__all__ = ["CHECK_MM", "OVERLAP", "PAGES", "assembly_order", "pdf_document", "tile_grid"]

#: Paper sizes (portrait, mm).
PAGES = {"A4": (210.0, 297.0), "Letter": (215.9, 279.4)}
#: Overlap of neighbouring tiles, mm.
OVERLAP = 10.0
#: Side of the 1:1 check square on every page, mm.
CHECK_MM = 10.0
_MARGIN, _FOOTER = 8.0, 18.0  # page margin and the band below the tile for the page label and square, mm
_LINE = 0.25 * 25.4 / 72  # 0.25 pt in mm


def tile_grid(width: float, height: float, page: str) -> tuple[tuple[float, float], int, int, float, float]:
    """Pages needed for a ``width x height`` mm sheet: page size, columns, rows and the tile's size.

    The page is turned to landscape when that needs fewer pages.

    >>> tile_grid(600, 400, "A4")[1:3]  # portrait A4: 4 columns of 194 mm wide tiles, 2 rows of 271 mm
    (4, 2)
    """
    best = None
    for pw, ph in (PAGES[page], PAGES[page][::-1]):
        tw, th = pw - 2 * _MARGIN, ph - _MARGIN - _FOOTER
        nx = max(1, math.ceil((width - OVERLAP) / (tw - OVERLAP) - 1e-9))
        ny = max(1, math.ceil((height - OVERLAP) / (th - OVERLAP) - 1e-9))
        if best is None or nx * ny < best[1] * best[2]:
            best = ((pw, ph), nx, ny, tw, th)
    return best


def assembly_order(parts) -> list[str]:
    """Part ids in gluing order: chain by chain (letters), along each chain (numbers); supports last.

    >>> assembly_order(["B1", "A10", "A2", "P1-", "A1"])
    ['A1', 'A2', 'A10', 'B1', 'P1-']
    """
    def key(pid):
        m = re.match(r"([A-Za-z]*)(\d*)(.*)", pid)
        return (pid.startswith("P"), len(m.group(1)), m.group(1), int(m.group(2) or 0), m.group(3))

    return sorted(parts, key=key)


class _Pen:
    """Draws a sheet drawing onto the page: sheet point ``(x, y)`` -> page ``(ox + k x, oy - k y)``.

    Given a ``window`` ``(xmin, ymin, xmax, ymax)`` in sheet units (a tile, clipped), what lies wholly outside it
    is left out: a sheet tiled onto many pages draws each path once, not once per page.
    """

    def __init__(self, pdf: FPDF, colors: dict, k: float, ox: float, oy: float, detail: bool = True,
                 window=None):
        self.pdf, self.colors, self.k, self.ox, self.oy, self.detail = pdf, colors, k, ox, oy, detail
        self.window = window

    def _seen(self, P, pad: float = 0.0) -> bool:
        """Whether points ``P (n, 2)`` grown by ``pad`` (sheet units) reach into the window."""
        if self.window is None:
            return True
        P = np.asarray(P, dtype=float).reshape(-1, 2)
        x0, y0, x1, y1 = self.window
        lo, hi = P.min(axis=0) - pad, P.max(axis=0) + pad
        return bool(lo[0] <= x1 and hi[0] >= x0 and lo[1] <= y1 and hi[1] >= y0)

    def xy(self, P):
        P = np.asarray(P, dtype=float).reshape(-1, 2)
        return list(zip((self.ox + self.k * P[:, 0]).tolist(), (self.oy - self.k * P[:, 1]).tolist(), strict=True))

    def color(self, name: str) -> None:
        self.pdf.set_draw_color(*hex_to_rgb(self.colors.get(name, "#000000")))

    def sheet(self, s) -> None:
        pdf = self.pdf
        pdf.set_line_width(_LINE)
        pad = 1.0 / self.k  # a millimetre on the page: more than a line's width
        self.color("cut")
        for P in s.outlines:
            if self._seen(P, pad):
                pdf.polyline(self.xy(P), polygon=True)
        self.color("cut_inner" if "cut_inner" in self.colors else "cut")
        for P in s.cut_lines:
            if self._seen(P, pad):
                pdf.polyline(self.xy(P))
        for x, y, r in s.circles:
            if self._seen([x, y], r + pad):
                (cx, cy), = self.xy([x, y])
                pdf.circle(cx, cy, self.k * r)
        if not self.detail:
            return
        for kind in SCORE_KINDS:
            self.folds([P for P in score_lines(s, kind) if self._seen(P, pad)], kind)
        self.color("engrave")
        for P in s.engrave:
            if self._seen(P, pad):
                pdf.polyline(self.xy(P))
        self.texts(s.texts)

    def folds(self, lines, kind: str) -> None:
        """Fold lines of ``kind`` as one stroked path in the style of every sheet format (``SCORE_DASHES``)."""
        if not lines:
            return
        # fpdf2's set_dash_pattern takes one dash and one gap; a path's style takes the dash-dot pattern.
        with self.pdf.new_path() as path:
            path.style.stroke_color = layer_color(self.colors, f"score_{kind}")
            path.style.stroke_width = _LINE
            path.style.stroke_dash_pattern = list(SCORE_DASHES[kind])
            path.style.fill_color = None
            path.style.auto_close = False
            for P in lines:
                (x, y), *rest = self.xy(P)
                path.move_to(x, y)
                for x, y in rest:
                    path.line_to(x, y)

    def texts(self, texts) -> None:
        pdf = self.pdf
        pdf.set_text_color(*hex_to_rgb(self.colors.get("engrave", "#000000")))
        for t in texts:
            if not self._seen([t.x, t.y], 0.6 * t.height * len(t.text) + t.height):  # the whole text, turned
                continue
            h = self.k * t.height
            a = math.radians(upright(t.angle_deg))
            ca, sa = math.cos(a), math.sin(a)
            w = 0.6 * h * len(t.text)  # Courier: 0.6 em advance, as the label boxes were fitted
            x0 = self.ox + self.k * t.x - 0.5 * w * ca + 0.33 * h * sa
            y0 = self.oy - (self.k * t.y - 0.5 * w * sa - 0.33 * h * ca)
            pdf.set_font("Courier", size=h * 72 / 25.4)
            with pdf.rotation(math.degrees(a), x0, y0):
                pdf.text(x0, y0, t.text.encode("latin-1", "replace").decode("latin-1"))


def _footer(pdf: FPDF, pw: float, ph: float, label: str) -> None:
    """Page label and the 1:1 check square in the band at the bottom of the page."""
    y = ph - _FOOTER + 4.0
    pdf.set_draw_color(0, 0, 0)
    pdf.set_line_width(_LINE)
    pdf.rect(_MARGIN, y, CHECK_MM, CHECK_MM)
    pdf.set_text_color(0, 0, 0)
    pdf.set_font("Helvetica", size=7.5)
    pdf.text(_MARGIN + CHECK_MM + 3, y + 4, f"check: this square is {CHECK_MM:g} x {CHECK_MM:g} mm when printed at "
                                           "100 % (actual size)")
    pdf.text(_MARGIN + CHECK_MM + 3, y + 8.5, label)


def _tile_marks(pdf: FPDF, x0: float, y0: float, tw: float, th: float, i: int, j: int, nx: int, ny: int) -> None:
    """Tile frame corners and dashed lines where the neighbouring tiles begin (the overlap to align)."""
    pdf.set_draw_color(120, 120, 120)
    c = 4.0
    for x, y, dx, dy in ((x0, y0, 1, 1), (x0 + tw, y0, -1, 1), (x0, y0 + th, 1, -1), (x0 + tw, y0 + th, -1, -1)):
        pdf.line(x, y, x + dx * c, y)
        pdf.line(x, y, x, y + dy * c)
    pdf.set_dash_pattern(1.0, 1.0)
    if i > 0:
        pdf.line(x0 + OVERLAP, y0, x0 + OVERLAP, y0 + th)
    if i < nx - 1:
        pdf.line(x0 + tw - OVERLAP, y0, x0 + tw - OVERLAP, y0 + th)
    if j > 0:
        pdf.line(x0, y0 + OVERLAP, x0 + tw, y0 + OVERLAP)
    if j < ny - 1:
        pdf.line(x0, y0 + th - OVERLAP, x0 + tw, y0 + th - OVERLAP)
    pdf.set_dash_pattern()


def _tiles(pdf: FPDF, s, colors: dict, mm: float, page: str, count: int, first_page: int, total: int) -> int:
    """The pages of sheet ``s``; returns how many."""
    W, H = s.width * mm, s.height * mm
    (pw, ph), nx, ny, tw, th = tile_grid(W, H, page)
    n = 0
    for j in range(ny):  # rows from the top of the sheet, like reading a page
        for i in range(nx):
            pdf.add_page(format=(pw, ph))
            left, top = i * (tw - OVERLAP), H - j * (th - OVERLAP)
            with pdf.rect_clip(_MARGIN, _MARGIN, tw, th):
                window = (left / mm, (top - th) / mm, (left + tw) / mm, top / mm)
                _Pen(pdf, colors, mm, _MARGIN - left, _MARGIN + top, window=window).sheet(s)
            _tile_marks(pdf, _MARGIN, _MARGIN, tw, th, i, j, nx, ny)
            n += 1
            _footer(pdf, pw, ph, f"sheet {s.index + 1}/{count}, tile {chr(65 + j)}{i + 1} (row {j + 1} of {ny}, "
                                 f"column {i + 1} of {nx}; overlap {OVERLAP:g} mm at the dashed lines) - page "
                                 f"{first_page + n} of {total}")
    return n


def _whole(pdf: FPDF, s, colors: dict, mm: float, count: int, page_no: int, total: int) -> None:
    """One page the size of the sheet (``page="sheet"``), the label in the sheet's bottom margin."""
    pdf.add_page(format=(s.width * mm, s.height * mm))
    _Pen(pdf, colors, mm, 0.0, s.height * mm).sheet(s)
    pdf.set_font("Helvetica", size=6)
    pdf.set_text_color(0, 0, 0)
    pdf.text(2.0, s.height * mm - 1.5, f"sheet {s.index + 1}/{count} - page {page_no} of {total}")


def _overview(pdf: FPDF, sheets, colors: dict, mm: float, page: str, total: int) -> None:
    """Page 1: a thumbnail of every sheet with its tile grid, the parts on it and the assembly order."""
    pw, ph = PAGES.get(page, PAGES["A4"])[::-1]  # landscape
    pdf.add_page(format=(pw, ph))
    pdf.set_font("Helvetica", "B", 14)
    pdf.set_text_color(0, 0, 0)
    pdf.text(_MARGIN, _MARGIN + 6, f"ctubes strips: {len(sheets)} sheet(s), {total} page(s)")
    _legend(pdf, colors, pw - _MARGIN - 110.0, _MARGIN + 4.5)
    cols = min(len(sheets), 3)
    rows = math.ceil(len(sheets) / cols)
    cw, ch = (pw - 2 * _MARGIN) / cols, (ph - _MARGIN - 14 - 34) / rows
    pdf.set_font("Helvetica", size=7)
    for n, s in enumerate(sheets):
        cx, cy = _MARGIN + (n % cols) * cw, _MARGIN + 12 + (n // cols) * ch
        k = min((cw - 6) / s.width, (ch - 14) / s.height)
        pdf.set_draw_color(150, 150, 150)
        pdf.rect(cx, cy, k * s.width, k * s.height)
        if page in PAGES:
            _, nx, ny, tw, th = tile_grid(s.width * mm, s.height * mm, page)
            pdf.set_dash_pattern(0.6, 0.6)
            for i in range(1, nx):
                x = cx + k / mm * i * (tw - OVERLAP)
                pdf.line(x, cy, x, cy + k * s.height)
            for j in range(1, ny):
                y = cy + k / mm * j * (th - OVERLAP)
                pdf.line(cx, y, cx + k * s.width, y)
            pdf.set_dash_pattern()
        _Pen(pdf, colors, k, cx, cy + k * s.height, detail=False).sheet(s)
        pdf.set_text_color(0, 0, 0)
        pdf.set_font("Helvetica", size=7)
        _caption(pdf, f"sheet {s.index + 1}: {', '.join(assembly_order(s.parts))}", cx, cy + k * s.height + 1.2,
                 cw - 6, cy + ch - 1.0)
    order = assembly_order([p for s in sheets for p in s.parts])
    pdf.set_font("Helvetica", size=8)
    pdf.set_xy(_MARGIN, ph - 32)
    pdf.multi_cell(pw - 2 * _MARGIN, 4, "Assembly order: " + " > ".join(order) + ". Each part is glued to the "
                   "next one along its strip (end labels) and to the parts named along its edges; assembly.png shows "
                   "where every part goes. Print at 100 % (actual size); the square on every page measures "
                   f"{CHECK_MM:g} mm.")
    _footer(pdf, pw, ph, f"overview - page 1 of {total}")


def _caption(pdf: FPDF, text: str, x: float, y: float, width: float, bottom: float, line: float = 3.0) -> None:
    """``text`` wrapped to ``width`` from ``(x, y)`` (mm, y down), cut short with "..." above ``bottom``: a sheet of
    many parts has a caption longer than its thumbnail is wide, which ran into the next sheet's (the whole order is
    on the page anyway, under "Assembly order")."""
    lines = pdf.multi_cell(width, line, text, dry_run=True, output="LINES")
    room = max(1, int((bottom - y) // line))
    if len(lines) > room:
        lines = lines[:room]
        last = lines[-1].rstrip(", ")
        while last and pdf.get_string_width(last + " ...") > width:
            last = last[:last.rfind(",")] if "," in last else last[:-1]
        lines[-1] = last + " ..."
    pdf.set_xy(x, y)
    pdf.multi_cell(width, line, "\n".join(lines))


def _legend(pdf: FPDF, colors: dict, x: float, y: float) -> None:
    """The fold styles, side by side from ``(x, y)`` (mm, y down): a short line of each and its name."""
    pen = _Pen(pdf, colors, 1.0, 0.0, 0.0)
    pdf.set_font("Helvetica", size=7.5)
    pdf.set_text_color(0, 0, 0)
    for kind in SCORE_KINDS:
        pen.folds([[(x, -y), (x + 12.0, -y)]], kind)
        pdf.text(x + 14.0, y + 1.0, SCORE_LABELS[kind])
        x += 55.0


#: The creation date written into strips.pdf: fixed, so that two runs give the same file.
_FIXED_DATE = datetime(2000, 1, 1, tzinfo=UTC)


def pdf_document(sheets, colors: dict, mm_per_unit: float, page: str = "A4") -> bytes:
    """strips.pdf: the overview page, then the sheets (tiled onto ``page``, or one page each for ``"sheet"``).

    Parameters
    ----------
    sheets : list of SheetDrawing
    colors : dict
        ``cut``, ``score``, ``engrave`` (and ``cut_inner``) as ``#rrggbb``.
    mm_per_unit : float
        Millimetres per drawing unit.
    page : {"A4", "Letter", "sheet"}
    """
    pdf = FPDF(unit="mm")
    pdf.set_auto_page_break(False)
    pdf.set_creator("ctubes")
    pdf.set_creation_date(_FIXED_DATE)  # same sheets, same bytes (fpdf2 would write the time of the run)
    pdf.set_title("ctubes strips")
    mm = float(mm_per_unit)
    counts = [1 if page not in PAGES else (lambda g: g[1] * g[2])(tile_grid(s.width * mm, s.height * mm, page))
              for s in sheets]
    total = 1 + sum(counts)
    _overview(pdf, sheets, colors, mm, page, total)
    done = 1
    for s in sheets:
        if page in PAGES:
            done += _tiles(pdf, s, colors, mm, page, len(sheets), done, total)
        else:
            done += 1
            _whole(pdf, s, colors, mm, len(sheets), done, total)
    return bytes(pdf.output())
