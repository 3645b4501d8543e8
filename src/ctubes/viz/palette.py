"""Strip colours shared by the 3D view, the flat view and the HTML snapshot."""

from __future__ import annotations

import numpy as np

__all__ = ["PALETTE", "strip_color"]

#: sRGB 0-255, soft tones like the paper's figures; strip ``s`` takes entry ``s mod len``.
PALETTE = np.array([
    [90, 150, 205], [235, 150, 80], [110, 185, 120], [215, 100, 110], [160, 130, 200],
    [205, 185, 90], [90, 190, 190], [200, 130, 170], [150, 150, 150], [120, 110, 90],
], dtype=np.uint8)


def strip_color(s: int) -> tuple[int, int, int]:
    """Colour of strip ``s``.

    >>> strip_color(0), strip_color(10) == strip_color(0)
    ((90, 150, 205), True)
    """
    r, g, b = (int(v) for v in PALETTE[int(s) % len(PALETTE)])
    return r, g, b
