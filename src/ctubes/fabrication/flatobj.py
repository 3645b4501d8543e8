"""The flat OBJ: unrolled strips at z = 0, groups and faces in the 3D tube's strip order."""

from __future__ import annotations

import numpy as np

from ctubes.io.atomic import atomic_write
from ctubes.io.mesh import format_float

__all__ = ["strip_rulings_from_chain", "write_flat_obj"]


def write_flat_obj(path, flat_strips, names, precision: int | None = None) -> None:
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
    lines = ["# ctubes flat strips (z = 0), model units; face order as in the 3D OBJ's strip groups"]
    body, base = [], 1
    for F, name in zip(flat_strips, names, strict=True):
        M = len(F)
        pts = F.reshape(-1, 2)  # A_0, B_0, A_1, B_1, ...
        lines += ["v " + format_float(x, precision) + " " + format_float(y, precision) + " 0" for x, y in pts]
        body.append(f"g {name}")
        for j in range(M - 1):
            a, b = base + 2 * j, base + 2 * j + 1
            body.append(f"f {a} {b} {b + 2} {a + 2}")
        base += len(pts)
    with atomic_write(path) as f:
        f.write("\n".join(lines + body) + "\n")


def strip_rulings_from_chain(flat_near, flat_far, quad_strip, strip: int, quad_j=None) -> np.ndarray:
    """Flat rulings ``(M, 2, 2)`` of one 3D strip taken from its chain's flat quads.

    With ``quad_j`` the quads are put in directrix order; where a loop chain was
    opened inside the strip (see ``layout._cyclic_start``) its two flat pieces lie
    apart, and the later piece is moved rigidly onto the ruling it shares with the
    earlier one, so the strip is one connected piece again.

    Examples
    --------
    >>> fn = np.array([[[0, 0], [1, 0]], [[0, 5], [1, 5]]], dtype=float)
    >>> ff = fn + [0.0, 1.0]
    >>> strip_rulings_from_chain(fn, ff, [0, 0], 0, quad_j=[1, 0])[:, :, 1].tolist()
    [[5.0, 5.0], [6.0, 6.0], [7.0, 7.0]]
    """
    qs = np.asarray(quad_strip)
    idx = np.flatnonzero(qs == strip)
    if quad_j is not None:
        idx = idx[np.argsort(np.asarray(quad_j)[idx], kind="stable")]
    near = np.asarray(flat_near, dtype=float)[idx]
    far = np.asarray(flat_far, dtype=float)[idx]
    breaks = np.flatnonzero(np.diff(idx) != 1) + 1
    for b in breaks:
        # move quads b.. so that near[b] lands on far[b - 1] (the same 3D ruling)
        z = lambda p: p[..., 0] + 1j * p[..., 1]  # noqa: E731
        src, dst = z(near[b]), z(far[b - 1])
        d_src, d_dst = src[1] - src[0], dst[1] - dst[0]
        rot = (d_dst / d_src) / abs(d_dst / d_src) if abs(d_src) > 0 and abs(d_dst) > 0 else 1.0
        for arr in (near, far):
            w = rot * (z(arr[b:]) - src[0]) + dst[0]
            arr[b:] = np.stack([w.real, w.imag], axis=-1)
    return np.concatenate([near[:1], far], axis=0)
