"""Text as engraved outlines, for cutters that cannot read fonts (``fabrication.text_outlines``)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ctubes.fabrication.drawing import upright

__all__ = ["outline_texts", "text_polylines"]

#: Advance of a character over the em size in the drawn text, as in the SVG's ``textLength``.
ADVANCE = 0.6


@lru_cache(maxsize=4096)
def _glyphs(text: str) -> tuple:
    """Closed contours of ``text`` at em size 1, centred on the origin, ``ADVANCE`` per character."""
    # matplotlib's font machinery loads its font cache: only when outlines are asked for
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextPath

    path = TextPath((0.0, 0.0), text, size=1.0, prop=FontProperties(family="DejaVu Sans Mono"))
    polys = [np.asarray(p, dtype=float) for p in path.to_polygons(closed_only=True) if len(p) >= 3]
    if not polys:
        return ()
    pts = np.concatenate(polys)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    sx = min(1.0, ADVANCE * len(text) / max(hi[0] - lo[0], 1e-12))  # never wider than the fitted label box
    return tuple((p - centre) * [sx, 1.0] for p in polys)


def text_polylines(text, x: float, y: float, angle_deg: float, height: float) -> list[np.ndarray]:
    """Closed outlines ``(k, 2)`` (first point repeated) of ``text`` centred at ``(x, y)``, reading upright.

    >>> P = text_polylines("A1", 10.0, 5.0, 0.0, 4.0)
    >>> len(P) > 1 and all(np.allclose(p[0], p[-1]) for p in P)
    True
    >>> pts = np.concatenate(P); bool(abs(pts[:, 0].mean() - 10) < 2 and pts[:, 1].max() - pts[:, 1].min() <= 4)
    True
    """
    a = np.radians(upright(angle_deg))
    c, s = np.cos(a), np.sin(a)
    R = height * np.array([[c, s], [-s, c]])
    out = []
    for p in _glyphs(text):
        q = p @ R + (x, y)
        out.append(q if np.allclose(q[0], q[-1]) else np.vstack([q, q[:1]]))
    return out


def outline_texts(sheet) -> None:
    """Replace the texts of a SheetDrawing by their outlines on its engrave layer."""
    for t in sheet.texts:
        sheet.engrave += text_polylines(t.text, t.x, t.y, t.angle_deg, t.height)
    sheet.texts = []
