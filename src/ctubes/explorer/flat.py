"""The flat view: every strip unrolled into the plane and laid out on sheets.

A strip's quads are planar (Algorithm 1), so unrolling is an isometry quad by
quad: each quad is expressed in its own plane's frame and attached to the rung
it shares with the previous one. ``ctubes.fabrication`` does the real layout
(nesting, labels, sheets) when it is installed; this is the explorer's quick
preview of it.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageDraw

from ctubes.core.metrics import strip_edges
from ctubes.viz.palette import strip_color

__all__ = ["flat_view_png", "layout", "unroll_strip", "unrolled_strips"]


def unroll_strip(left, right) -> tuple[np.ndarray, np.ndarray]:
    """Unroll the strip between two polylines whose quads are planar.

    Parameters
    ----------
    left, right : (M, 3) float array
        Gluing curves bounding the strip; quad ``j`` is ``left[j], right[j], right[j+1], left[j+1]``.

    Returns
    -------
    left2, right2 : (M, 2) float arrays
        Developed positions; every edge length and diagonal of every quad is kept.

    Examples
    --------
    >>> L = np.array([[0.0, 0, 0], [0, 0, 1], [0, 1, 2]])
    >>> R = L + [1.0, 0, 0]
    >>> l2, r2 = unroll_strip(L, R)
    >>> bool(np.isclose(np.linalg.norm(l2[2] - l2[1]), np.sqrt(2)))
    True
    """
    A = np.asarray(left, dtype=float)
    B = np.asarray(right, dtype=float)
    M = A.shape[0]
    a2 = np.zeros((M, 2))
    b2 = np.zeros((M, 2))
    b2[0] = [np.linalg.norm(B[0] - A[0]), 0.0]
    for j in range(M - 1):
        e3 = B[j] - A[j]
        ex = e3 / np.linalg.norm(e3)
        # In-plane axis pointing ahead (towards rung j + 1): the quad lies on that side of rung j.
        ahead = 0.5 * (A[j + 1] + B[j + 1]) - A[j]
        ey = ahead - (ahead @ ex) * ex
        ey /= np.linalg.norm(ey)
        e2 = b2[j] - a2[j]
        fx = e2 / np.linalg.norm(e2)
        fy = np.array([-fx[1], fx[0]])
        for P3, out in ((A[j + 1], a2), (B[j + 1], b2)):
            d = P3 - A[j]
            out[j + 1] = a2[j] + (d @ ex) * fx + (d @ ey) * fy
    return a2, b2


def unrolled_strips(vertices, closed_generatrix: bool, edges=None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Unroll every strip of a tube, see :func:`unroll_strip`.

    ``edges`` (E, 2) int array: a line network's strips, one per graph edge ``(u, v)`` between gluing
    curves ``u`` and ``v``; None for the strips around the generatrix polygon.
    """
    V = np.asarray(vertices, dtype=float)
    N = V.shape[1]
    if edges is None:
        edges = strip_edges(N, closed_generatrix)
    return [unroll_strip(V[:, u], V[:, v]) for u, v in np.asarray(edges).reshape(-1, 2)]


def layout(strips2d, gap: float = 0.1) -> list[np.ndarray]:
    """Place unrolled strips side by side, each rotated so its long axis is horizontal.

    Returns
    -------
    list of (2M, 2) float arrays: closed outlines (left curve, then right curve reversed)
    """
    outlines = []
    y = 0.0
    for a2, b2 in strips2d:
        P = np.vstack([a2, b2[::-1]])
        c = P.mean(axis=0)
        _, _, vt = np.linalg.svd(P - c, full_matrices=False)
        Q = (P - c) @ vt.T
        Q -= Q.min(axis=0)
        Q[:, 1] += y
        y = Q[:, 1].max() + gap * max(float(np.ptp(Q[:, 0])), 1e-12) * 0.05 + gap
        outlines.append(Q)
    return outlines


def flat_view_png(vertices, closed_generatrix: bool, edges=None, size=(560, 360)) -> bytes:
    """PNG of the unrolled strips with their labels ``S0, S1, ...`` (one colour per strip, as in 3D).

    ``edges``: a line network's graph, see :func:`unrolled_strips`.
    """
    outlines = layout(unrolled_strips(vertices, closed_generatrix, edges))
    W, H = size
    img = Image.new("RGB", (W, H), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    allp = np.vstack(outlines)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    s = 0.92 * min(W / max(hi[0] - lo[0], 1e-12), H / max(hi[1] - lo[1], 1e-12))
    off = np.array([W, H]) / 2 - s * (lo + hi) / 2
    for k, Q in enumerate(outlines):
        pts = Q * s + off
        pts[:, 1] = H - pts[:, 1]
        draw.polygon([tuple(p) for p in pts], fill=tuple(strip_color(k)), outline=(40, 40, 40))
        c = pts.mean(axis=0)
        draw.text((float(c[0]) - 8, float(c[1]) - 6), f"S{k}", fill=(0, 0, 0))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()
