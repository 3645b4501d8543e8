"""PDF for print-and-cut (one page per sheet, true scale), written directly; PNG overview with matplotlib.

The PDF is drawn with the page's own operators: lines in points at 72 / 25.4 points
per millimetre, text in the standard Courier font (advance 0.6 em, inside the label
boxes that were fitted), so printing at 100 % gives parts at size; the calibration
square on every sheet checks it.
"""

from __future__ import annotations

import io
import math
import zlib

from ctubes.fabrication.drawing import hex_to_rgb, upright
from ctubes.io.atomic import atomic_write_bytes

__all__ = ["pdf_bytes", "png_bytes", "POINTS_PER_INCH", "write_pdf", "write_png"]

POINTS_PER_INCH = 72.0


def _rgb(color: str) -> str:
    r, g, b = hex_to_rgb(color)
    return f"{r / 255:.3f} {g / 255:.3f} {b / 255:.3f}"


def _esc(text: str) -> str:
    return text.replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)")


def _page_stream(s, colors: dict, k: float) -> bytes:
    """Content stream of one sheet; ``k`` points per drawing unit."""
    out = [f"{k:.6f} 0 0 {k:.6f} 0 0 cm", "1 J 1 j"]
    lw = 0.25 / k  # 0.25 pt lines

    def poly(P, closed):
        pts = " ".join(f"{x:.3f} {y:.3f} {'m' if i == 0 else 'l'}" for i, (x, y) in enumerate(P))
        return pts + (" h S" if closed else " S")

    out.append(f"{lw:.5f} w 0 0 0 RG")
    out += [poly(P, True) for P in s.outlines]
    out += [poly(P, False) for P in s.cut_lines]
    for x, y, r in s.circles:
        # Four Bezier arcs.
        c = 0.5523 * r
        out.append(f"{x + r:.3f} {y:.3f} m {x + r:.3f} {y + c:.3f} {x + c:.3f} {y + r:.3f} {x:.3f} {y + r:.3f} c "
                   f"{x - c:.3f} {y + r:.3f} {x - r:.3f} {y + c:.3f} {x - r:.3f} {y:.3f} c "
                   f"{x - r:.3f} {y - c:.3f} {x - c:.3f} {y - r:.3f} {x:.3f} {y - r:.3f} c "
                   f"{x + c:.3f} {y - r:.3f} {x + r:.3f} {y - c:.3f} {x + r:.3f} {y:.3f} c h S")
    if s.score:
        out.append(f"[{2.0 / k:.4f} {1.5 / k:.4f}] 0 d 0.45 0.45 0.45 RG")
        out += [poly(P, False) for P in s.score]
        out.append("[] 0 d")
    if s.engrave:
        out.append(f"{_rgb(colors['engrave'])} RG")
        out += [poly(P, False) for P in s.engrave]
    out.append(f"{_rgb(colors['engrave'])} rg")
    for t in s.texts:
        a = math.radians(upright(t.angle_deg))
        ca, sa = math.cos(a), math.sin(a)
        # Centre the text: half the advance back along the baseline, a third of the em down.
        w = 0.6 * t.height * len(t.text)
        x0 = t.x - 0.5 * w * ca + 0.33 * t.height * sa
        y0 = t.y - 0.5 * w * sa - 0.33 * t.height * ca
        out.append(f"BT /F1 {t.height:.4f} Tf {ca:.6f} {sa:.6f} {-sa:.6f} {ca:.6f} {x0:.4f} {y0:.4f} Tm "
                   f"({_esc(t.text)}) Tj ET")
    return "\n".join(out).encode("latin-1", errors="replace")


def pdf_bytes(sheets, colors: dict, mm_per_unit: float) -> bytes:
    """One page per sheet, page size = sheet size, drawn at 1:1 (print at 100 %)."""
    k = POINTS_PER_INCH * mm_per_unit / 25.4
    objects: list[bytes] = []

    def add(body: bytes) -> int:
        objects.append(body)
        return len(objects)

    catalog = add(b"")  # filled below
    pages = add(b"")
    font = add(b"<< /Type /Font /Subtype /Type1 /BaseFont /Courier /Encoding /WinAnsiEncoding >>")
    kids = []
    for s in sheets:
        data = zlib.compress(_page_stream(s, colors, k))
        content = add(b"<< /Length %d /Filter /FlateDecode >>\nstream\n" % len(data) + data + b"\nendstream")
        kids.append(add((f"<< /Type /Page /Parent {pages} 0 R /MediaBox [0 0 {s.width * k:.3f} {s.height * k:.3f}] "
                         f"/Resources << /Font << /F1 {font} 0 R >> >> /Contents {content} 0 R >>").encode()))
    objects[catalog - 1] = f"<< /Type /Catalog /Pages {pages} 0 R >>".encode()
    objects[pages - 1] = (f"<< /Type /Pages /Kids [{' '.join(f'{p} 0 R' for p in kids)}] /Count {len(kids)} >>"
                          ).encode()
    info = add(b"<< /Title (ctubes strips) /Creator (ctubes) >>")
    buf = io.BytesIO()
    buf.write(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for i, body in enumerate(objects, start=1):
        offsets.append(buf.tell())
        buf.write(b"%d 0 obj\n" % i + body + b"\nendobj\n")
    xref = buf.tell()
    buf.write(b"xref\n0 %d\n0000000000 65535 f \n" % (len(objects) + 1))
    for off in offsets:
        buf.write(b"%010d 00000 n \n" % off)
    buf.write(b"trailer\n<< /Size %d /Root %d 0 R /Info %d 0 R >>\nstartxref\n%d\n%%%%EOF\n"
              % (len(objects) + 1, catalog, info, xref))
    return buf.getvalue()


def png_bytes(sheets, colors: dict, mm_per_unit: float, dpi: float = 60.0, gap: float = 20.0) -> bytes:
    """Overview picture of every sheet side by side (segment ids only; small labels would not be legible)."""
    import matplotlib  # pyplot takes most of a second to import: only when a PNG is asked for

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.patches import Circle, Polygon

    total_w = sum(s.width for s in sheets) + gap * (len(sheets) - 1)
    H = max(s.height for s in sheets)
    scale_in = mm_per_unit / 25.4
    fig = plt.figure(figsize=(max(total_w * scale_in, 1.0), max(H * scale_in, 1.0)), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, total_w)
    ax.set_ylim(0, H)
    ax.set_aspect("equal")
    ax.axis("off")
    unit_pt = POINTS_PER_INCH * scale_in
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
        if s.score:
            ax.add_collection(LineCollection([sh(P) for P in s.score], colors=colors["score"], lw=0.3))
        if s.engrave:
            ax.add_collection(LineCollection([sh(P) for P in s.engrave], colors=colors["engrave"], lw=0.3))
        for t in s.texts:
            if t.kind in ("id", "note"):
                ax.text(t.x + x0, t.y, t.text, rotation=upright(t.angle_deg), rotation_mode="anchor", ha="center",
                        va="center", family="monospace", fontsize=max(t.height * unit_pt, 0.5),
                        color=colors["engrave"])
        x0 += s.width + gap
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def write_pdf(path, sheets, colors: dict, mm_per_unit: float) -> None:
    """Write :func:`pdf_bytes` atomically."""
    atomic_write_bytes(path, pdf_bytes(sheets, colors, mm_per_unit))


def write_png(path, sheets, colors: dict, mm_per_unit: float, dpi: float = 60.0) -> None:
    """Write :func:`png_bytes` atomically."""
    atomic_write_bytes(path, png_bytes(sheets, colors, mm_per_unit, dpi))
