"""PDF (one page per sheet, true scale, for print-and-cut) and the PNG overview, with matplotlib (Agg)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.backends.backend_pdf import PdfPages  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from ..io.atomic import atomic_write_bytes  # noqa: E402
from .drawing import upright  # noqa: E402

POINTS_PER_INCH = 72.0


def _draw(ax, s, colors, mm_per_unit: float, print_mode: bool):
    lw = 0.3 if print_mode else 0.5
    for P in s.outlines:
        ax.add_patch(Polygon(P, closed=True, fill=not print_mode, facecolor="#f3efe6", edgecolor=colors["cut"]
                             if not print_mode else "black", lw=lw))
    for x, y, r in s.circles:
        ax.add_patch(Circle((x, y), r, fill=False, edgecolor="black" if print_mode else colors["cut"], lw=lw))
    if s.score:
        ax.add_collection(LineCollection(s.score, colors="#777777" if print_mode else colors["score"],
                                         linestyles=(0, (4, 3)), lw=lw * 0.7))
    if s.engrave:
        ax.add_collection(LineCollection(s.engrave, colors=colors["engrave"], lw=lw * 0.7))
    if not print_mode:
        ax.add_patch(Polygon([(0, 0), (s.width, 0), (s.width, s.height), (0, s.height)], closed=True, fill=False,
                             edgecolor="#999999", lw=0.8))
    unit_pt = POINTS_PER_INCH * mm_per_unit / 25.4  # points per drawing unit at true scale
    for t in s.texts:
        ax.text(t.x, t.y, t.text, rotation=upright(t.angle_deg), rotation_mode="anchor", ha="center", va="center",
                family="monospace", fontsize=max(t.height * unit_pt, 0.5),
                color=colors["engrave"])


def pdf_bytes(sheets, colors: dict, mm_per_unit: float) -> bytes:
    """One page per sheet, page size = sheet size, drawn at 1:1 (print at 100 %)."""
    buf = io.BytesIO()
    with PdfPages(buf, metadata={"Title": "ctubes strips", "Creator": "ctubes"}) as pdf:
        for s in sheets:
            win, hin = s.width * mm_per_unit / 25.4, s.height * mm_per_unit / 25.4
            fig = plt.figure(figsize=(win, hin))
            ax = fig.add_axes((0, 0, 1, 1))
            ax.set_xlim(0, s.width)
            ax.set_ylim(0, s.height)
            ax.set_aspect("equal")
            ax.axis("off")
            _draw(ax, s, colors, mm_per_unit, print_mode=True)
            pdf.savefig(fig)
            plt.close(fig)
    return buf.getvalue()


def png_bytes(sheets, colors: dict, mm_per_unit: float, dpi: float = 60.0, gap: float = 20.0) -> bytes:
    """Overview picture of every sheet side by side."""
    total_w = sum(s.width for s in sheets) + gap * (len(sheets) - 1)
    H = max(s.height for s in sheets)
    scale_in = mm_per_unit / 25.4
    fig = plt.figure(figsize=(max(total_w * scale_in, 1.0), max(H * scale_in, 1.0)), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    x0 = 0.0
    for s in sheets:
        sub = ax.inset_axes((x0 / total_w, 0, s.width / total_w, s.height / H))
        sub.set_xlim(0, s.width)
        sub.set_ylim(0, s.height)
        sub.set_aspect("equal")
        sub.axis("off")
        _draw(sub, s, colors, mm_per_unit, print_mode=False)
        x0 += s.width + gap
    ax.axis("off")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def write_pdf(path, sheets, colors: dict, mm_per_unit: float) -> None:
    atomic_write_bytes(path, pdf_bytes(sheets, colors, mm_per_unit))


def write_png(path, sheets, colors: dict, mm_per_unit: float, dpi: float = 60.0) -> None:
    atomic_write_bytes(path, png_bytes(sheets, colors, mm_per_unit, dpi))
