"""Sheet drawings: the placed primitives every writer (SVG, DXF, PDF, PNG) draws.

Layers are operations, in the order a cutter should run them (:data:`LAYERS`): ``engrave``
(labels, ticks), ``score_mountain`` and ``score_valley`` (fold lines, as seen on the drawn
face), ``cut_inner`` (slits and holes) and last ``cut`` (outlines), so that no part falls out
of the sheet before the work inside it is done. Coordinates are drawing units with the
origin at the sheet's lower-left corner, y up.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["hex_to_rgb", "is_closed", "LAYERS", "layer_color", "SCORE_DASHES", "SCORE_KINDS", "SCORE_LABELS",
           "score_lines", "SheetDrawing", "Text", "transform", "upright"]

#: The layers in file (and cutting) order.
LAYERS = ("engrave", "score_mountain", "score_valley", "cut_inner", "cut")
#: The kinds of fold line, as seen on the drawn face.
SCORE_KINDS = ("mountain", "valley")
#: Dash pattern of each kind of fold line in millimetres on the sheet (dash, gap, dash, gap ...), the same in
#: SVG, PDF and PNG (DXF uses its standard DASHDOT and DASHED linetypes): mountains dash-dotted, valleys
#: dashed, as in paper craft.
SCORE_DASHES = {"mountain": (2.0, 1.0, 0.4, 1.0), "valley": (2.0, 1.5)}
#: Legend text of each kind (PDF overview page, PNG).
SCORE_LABELS = {"mountain": "mountain fold (dash-dot)", "valley": "valley fold (dashed)"}


def is_closed(P) -> bool:
    """Whether polyline ``P (k, 2)`` ends where it starts (a closed inner cut)."""
    return len(P) > 2 and bool(np.allclose(P[0], P[-1]))


def layer_color(colors: dict, layer: str) -> str:
    """Stroke colour of ``layer``: its own entry in ``colors``, else its operation's (``score_valley``: ``score``)."""
    return colors.get(layer) or colors.get(layer.split("_")[0], "#000000")


def score_lines(sheet, kind: str) -> list:
    """The score lines ``(k, 2)`` of ``sheet`` (a :class:`SheetDrawing`) that are of ``kind``.

    A line without a kind in ``score_kinds`` counts as a valley fold.

    >>> s = SheetDrawing(0, 10, 10, score=[np.zeros((2, 2)), np.ones((2, 2))], score_kinds=["mountain"])
    >>> len(score_lines(s, "mountain")), len(score_lines(s, "valley"))
    (1, 1)
    """
    kinds = list(sheet.score_kinds) + ["valley"] * (len(sheet.score) - len(sheet.score_kinds))
    return [P for P, k in zip(sheet.score, kinds, strict=True) if k == kind]


@dataclass(frozen=True)
class Text:
    """Text centred at ``(x, y)``, rotated ``angle_deg`` counter-clockwise, em ``height``."""

    text: str
    x: float
    y: float
    angle_deg: float
    height: float
    kind: str = "id"  # id | neighbour | index | note


@dataclass
class SheetDrawing:
    """Everything on one sheet.

    Attributes
    ----------
    width, height : float
    outlines : list of (P, 2) arrays
        Closed cut polygons (the last point is not repeated).
    circles : list of (x, y, r)
        Cut holes.
    cut_lines : list of (k, 2) arrays
        Inner cuts other than holes: zipper slits, open lines or closed (first point repeated) when they have a width.
    score : list of (k, 2) arrays
        Open fold polylines (score lines).
    score_kinds : list of str
        ``"mountain"`` or ``"valley"`` for each score line, as seen on the drawn face.
    engrave : list of (k, 2) arrays
        Open engraved polylines (ticks, calibration marks).
    texts : list of Text
    parts : list of str
        Ids of the segments on this sheet.
    part_area : float
    """

    index: int
    width: float
    height: float
    outlines: list = field(default_factory=list)
    circles: list = field(default_factory=list)
    cut_lines: list = field(default_factory=list)
    score: list = field(default_factory=list)
    score_kinds: list = field(default_factory=list)
    engrave: list = field(default_factory=list)
    texts: list = field(default_factory=list)
    parts: list = field(default_factory=list)
    part_area: float = 0.0

    @property
    def material_use(self) -> float:
        return self.part_area / (self.width * self.height)


def upright(angle_deg: float) -> float:
    """The same text direction turned so it never reads upside down: in (-90, 90].

    >>> upright(180.0), upright(-120.0), upright(45.0)
    (0.0, 60.0, 45.0)
    """
    a = (angle_deg + 180.0) % 360.0 - 180.0
    if a > 90.0:
        a -= 180.0
    elif a <= -90.0:
        a += 180.0
    return float(a)


def hex_to_rgb(color: str) -> tuple[int, int, int]:
    """``#rrggbb`` to an integer triple."""
    c = color.lstrip("#")
    if len(c) == 3:
        c = "".join(ch * 2 for ch in c)
    return int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)


def transform(points, angle: float, offset) -> np.ndarray:
    """``R(angle) p + offset`` for ``points (..., 2)``."""
    c, s = np.cos(angle), np.sin(angle)
    p = np.asarray(points, dtype=float)
    return np.stack([c * p[..., 0] - s * p[..., 1] + offset[0], s * p[..., 0] + c * p[..., 1] + offset[1]], axis=-1)
