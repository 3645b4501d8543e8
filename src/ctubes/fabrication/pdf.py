"""strips.pdf and strips.png: the PDF through fpdf2 (:mod:`ctubes.fabrication.printing`), the PNG overview
with matplotlib.

The PDF starts with an overview page and tiles each sheet onto ``page`` (A4 or Letter) at 1:1, or
prints one page per sheet at the sheet's size (``page="sheet"``); text is the standard Courier font
(advance 0.6 em, inside the label boxes that were fitted).
"""

from __future__ import annotations

import io

from ctubes.fabrication.drawing import SCORE_DASHES, SCORE_KINDS, SCORE_LABELS, layer_color, score_lines, upright
from ctubes.io.atomic import atomic_write_bytes

__all__ = ["pdf_bytes", "png_bytes", "png_figure", "POINTS_PER_INCH", "write_pdf", "write_png"]

POINTS_PER_INCH = 72.0


def pdf_bytes(sheets, colors: dict, mm_per_unit: float, page: str = "A4") -> bytes:
    """The PDF of :func:`ctubes.fabrication.printing.pdf_document`."""
    from ctubes.fabrication.printing import pdf_document  # fpdf2 takes a quarter of a second to import: when asked

    return pdf_document(sheets, colors, mm_per_unit, page)


#: Largest strips.png, in pixels (width x height); the resolution is lowered to stay under it.
MAX_PNG_PIXELS = 16_000_000


def png_bytes(sheets, colors: dict, mm_per_unit: float, dpi: float = 60.0, gap: float = 20.0) -> bytes:
    """Overview picture of every sheet side by side (segment ids only; small labels would not be legible)."""
    fig, dpi = png_figure(sheets, colors, mm_per_unit, dpi, gap)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def png_figure(sheets, colors: dict, mm_per_unit: float, dpi: float = 60.0, gap: float = 20.0):
    """The matplotlib figure of :func:`png_bytes` and the resolution to save it at.

    Fold lines are one ``LineCollection`` per kind, its ``gid`` the SVG layer's (``score_mountain``,
    ``score_valley``), dashed as in every sheet format, with a legend.
    """
    # the Agg canvas of this figure alone, without pyplot (a tenth of a second more to import), only when asked for
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Polygon

    total_w = sum(s.width for s in sheets) + gap * (len(sheets) - 1)
    H = max(s.height for s in sheets)
    scale_in = mm_per_unit / 25.4
    size_in = (max(total_w * scale_in, 1.0), max(H * scale_in, 1.0))
    # bounded in pixels whatever the units and the number of sheets (600 x 400 in at 60 dpi would be 6 GB)
    dpi = min(float(dpi), (MAX_PNG_PIXELS / (size_in[0] * size_in[1])) ** 0.5)
    fig = Figure(figsize=size_in, dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, total_w)
    ax.set_ylim(0, H)
    ax.set_aspect("equal")
    ax.axis("off")
    unit_pt = POINTS_PER_INCH * scale_in

    def fold_style(kind, lw):
        # As long on the picture as on the sheet (the figure is the sheets' size); matplotlib scales dashes by lw.
        return 0.0, [d * POINTS_PER_INCH / 25.4 / lw for d in SCORE_DASHES[kind]]

    x0 = 0.0
    for s in sheets:
        def sh(P, x0=x0):
            return [(x + x0, y) for x, y in P]

        ax.add_patch(Polygon(sh([(0, 0), (s.width, 0), (s.width, s.height), (0, s.height)]), closed=True,
                             fill=False, edgecolor="#999999", lw=0.8))
        ax.add_collection(PatchCollection([Polygon(sh(P), closed=True) for P in s.outlines], facecolor="#f3efe6",
                                          edgecolor=colors["cut"], lw=0.5))
        if s.cut_lines:
            ax.add_collection(LineCollection([sh(P) for P in s.cut_lines], colors=colors["cut"], lw=0.5))
        if s.circles:
            ax.add_collection(PatchCollection([Circle((x + x0, y), r) for x, y, r in s.circles], facecolor="none",
                                              edgecolor=colors["cut"], lw=0.3))
        for kind in SCORE_KINDS:
            lines = score_lines(s, kind)
            if lines:
                ax.add_collection(LineCollection([sh(P) for P in lines], colors=layer_color(colors, f"score_{kind}"),
                                                 lw=0.3, linestyles=[fold_style(kind, 0.3)], gid=f"score_{kind}"))
        if s.engrave:
            ax.add_collection(LineCollection([sh(P) for P in s.engrave], colors=colors["engrave"], lw=0.3))
        for t in s.texts:
            if t.kind in ("id", "note"):
                ax.text(t.x + x0, t.y, t.text, rotation=upright(t.angle_deg), rotation_mode="anchor", ha="center",
                        va="center", family="monospace", fontsize=max(t.height * unit_pt, 0.5),
                        color=colors["engrave"])
        x0 += s.width + gap
    handles = [Line2D([], [], color=layer_color(colors, f"score_{kind}"), lw=1.0, linestyle=fold_style(kind, 1.0))
               for kind in SCORE_KINDS]
    fig.legend(handles, [SCORE_LABELS[kind] for kind in SCORE_KINDS], loc="upper right", fontsize=12,
               framealpha=0.85, handlelength=4)
    return fig, dpi


def write_pdf(path, sheets, colors: dict, mm_per_unit: float, page: str = "A4") -> None:
    """Write :func:`pdf_bytes` atomically."""
    atomic_write_bytes(path, pdf_bytes(sheets, colors, mm_per_unit, page))


def write_png(path, sheets, colors: dict, mm_per_unit: float, dpi: float = 60.0) -> None:
    """Write :func:`png_bytes` atomically."""
    atomic_write_bytes(path, png_bytes(sheets, colors, mm_per_unit, dpi))
