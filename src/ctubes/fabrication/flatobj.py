"""The flat OBJ: unrolled strips at z = 0, groups and faces in the 3D tube's strip order."""

from __future__ import annotations

import numpy as np

from ..io.atomic import atomic_write


def write_flat_obj(path, flat_strips, names, precision: int = 12) -> None:
    """Write flat strips as quads at ``z = 0``.

    Parameters
    ----------
    path : str or Path
    flat_strips : list of (M, 2, 2) float arrays
        Flat rulings ``(A_j, B_j)`` of each strip, model units.
    names : list of str
        Group names (``strip_0``, ... like :func:`ctubes.io.write_obj`).

    Face ``j`` of group ``strip_s`` is ``A_j, B_j, B_{j+1}, A_{j+1}``, the flat image of
    the 3D face ``G[j, s], G[j, s+1], G[j+1, s+1], G[j+1, s]``: same order, same corners.
    """
    fmt = f"%.{precision}g"
    lines = ["# ctubes flat strips (z = 0), model units; face order as in the 3D OBJ's strip groups"]
    body, base = [], 1
    for F, name in zip(flat_strips, names, strict=True):
        M = len(F)
        pts = F.reshape(-1, 2)  # A_0, B_0, A_1, B_1, ...
        lines += ["v " + fmt % x + " " + fmt % y + " 0" for x, y in pts]
        body.append(f"g {name}")
        for j in range(M - 1):
            a, b = base + 2 * j, base + 2 * j + 1
            body.append(f"f {a} {b} {b + 2} {a + 2}")
        base += len(pts)
    with atomic_write(path) as f:
        f.write("\n".join(lines + body) + "\n")


def strip_rulings_from_chain(flat_near, flat_far, quad_strip, strip: int) -> np.ndarray:
    """Flat rulings ``(M, 2, 2)`` of one 3D strip taken from its chain's flat quads."""
    idx = np.flatnonzero(np.asarray(quad_strip) == strip)
    return np.concatenate([flat_near[idx[:1]], flat_far[idx]], axis=0)
