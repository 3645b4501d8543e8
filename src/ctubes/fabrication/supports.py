"""Torsion-free support structures of a discrete C-tube (Appendix C).

The node axes are the rulings of the support patches, from directrix vertex
``X[j]`` to gluing-curve vertex ``G[j, i]``. Axes ``(j, i)`` and ``(j + 1, i)`` span
a planar support quad, so they are coplanar (torsion-free along ``t``); the axes
of one cross-section all meet at ``X[j]`` (coplanar along ``u``). Beams along the
gluing-curve edges whose middle plane is that support quad are therefore
torsion-free too.
"""

from __future__ import annotations

import numpy as np

from ctubes._validate import as_float_array
from ctubes.errors import InvalidInputError
from ctubes.io.atomic import atomic_write
from ctubes.io.mesh import format_float
from ctubes.tolerances import TINY

__all__ = ["axis_beams", "axis_coplanarity", "edge_beams", "node_axes", "support_strips", "write_supports_obj"]


def node_axes(directrix, vertices) -> np.ndarray:
    """Node axes as segments ``(M, N, 2, 3)``: ``[j, i] = (X[j], G[j, i])``.

    Examples
    --------
    >>> import ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 60, closed=True)
    >>> tube = ctubes.build_tube(X, ctubes.regular_polygon(3, 0.3))
    >>> node_axes(tube.directrix, tube.vertices).shape
    (60, 3, 2, 3)
    """
    X = as_float_array("directrix", directrix, ("M", 3), min_sizes={0: 2})
    V = as_float_array("vertices", vertices, (X.shape[0], "N", 3))
    return np.stack([np.broadcast_to(X[:, None, :], V.shape), V], axis=2)


def support_strips(directrix, vertices) -> np.ndarray:
    """Support patches as quad strips ``(N, M, 2, 3)``: strip ``i`` has rulings ``(X[j], G[j, i])``.

    They are developable (each quad planar), so they unroll like the tube's strips.
    """
    return node_axes(directrix, vertices).transpose(1, 0, 2, 3).copy()


def axis_coplanarity(directrix, vertices) -> float:
    """Largest distance between adjacent node axes' lines along ``t``, relative to the axes' length.

    Zero for a torsion-free structure; for a C-tube it is the non-planarity of the
    support quads, at round-off level.
    """
    A = node_axes(directrix, vertices)
    p0, d0 = A[:-1, :, 0], A[:-1, :, 1] - A[:-1, :, 0]
    p1, d1 = A[1:, :, 0], A[1:, :, 1] - A[1:, :, 0]
    n = np.cross(d0, d1)
    nn = np.linalg.norm(n, axis=-1)
    L = 0.5 * (np.linalg.norm(d0, axis=-1) + np.linalg.norm(d1, axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = np.abs(np.sum((p1 - p0) * n, axis=-1)) / nn
    # Parallel axes are coplanar whenever they are not skew, which the planar quad guarantees.
    dist = np.where(nn > 1e-14 * L**2, dist, 0.0)
    return float(np.max(dist / np.maximum(L, TINY)))


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), TINY)


def edge_beams(directrix, vertices, width: float, height: float) -> np.ndarray:
    """Prismatic beams along the gluing-curve edges, middle plane = support quad: ``(M - 1, N, 8, 3)``.

    Corners 0-3 are the face at ``-width/2`` along the support quad's normal (top at the
    gluing curve, bottom ``height`` in along the node axes), 4-7 the same at ``+width/2``.
    """
    A = node_axes(directrix, vertices)
    X, G = A[..., 0, :], A[..., 1, :]
    axis_in = _unit(X - G)
    top0, top1 = G[:-1], G[1:]
    bot0, bot1 = top0 + height * axis_in[:-1], top1 + height * axis_in[1:]
    n = _unit(np.cross(top1 - top0, axis_in[:-1] + axis_in[1:]))
    face = np.stack([top0, top1, bot1, bot0], axis=2)
    off = 0.5 * width * n[:, :, None, :]
    return np.concatenate([face - off, face + off], axis=2)


def axis_beams(directrix, vertices, width: float, height: float) -> np.ndarray:
    """Prismatic beams around each node axis, ``(M, N, 8, 3)``; ``width`` across the support patches."""
    A = node_axes(directrix, vertices)
    X, G = A[..., 0, :], A[..., 1, :]
    d = _unit(G - X)
    t = np.gradient(G, axis=0)
    wdir = _unit(np.cross(d, t))
    hdir = _unit(np.cross(wdir, d))
    corners = []
    for sw, sh in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        corners.append(0.5 * (sw * width * wdir + sh * height * hdir))
    C = np.stack(corners, axis=2)
    return np.concatenate([X[:, :, None, :] + C, G[:, :, None, :] + C], axis=2)


_BOX_FACES = ((0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7))


def write_supports_obj(path, directrix, vertices, beam_width: float, beam_height: float,
                       precision: int | None = None) -> dict:
    """Write node axes, support patches and beams as an OBJ file (model units).

    Groups: ``node_axes`` (``l`` segments), ``support_patches`` (planar quads
    ``X[j], G[j, i], G[j + 1, i], X[j + 1]``, grouped per gluing curve as ``support_i``),
    ``edge_beams`` and ``axis_beams`` (boxes of six quads).

    Returns
    -------
    dict
        Counts: ``axes``, ``patch_quads``, ``edge_beams``, ``axis_beams``.
    """
    if not (beam_width > 0 and beam_height > 0):
        raise InvalidInputError(f"beam_width, beam_height: expected positive, received {beam_width}, {beam_height}")
    A = node_axes(directrix, vertices)
    M, N = A.shape[:2]
    lines = ["# ctubes torsion-free support structure (Appendix C), model units"]
    points: list[np.ndarray] = []

    def add(P):
        start = sum(len(p) for p in points)
        points.append(np.asarray(P).reshape(-1, 3))
        return start + 1

    body = []
    base = add(A.reshape(-1, 3))
    body.append("g node_axes")
    body += [f"l {base + 2 * k} {base + 2 * k + 1}" for k in range(M * N)]
    X = A[:, 0, 0]
    base_x = add(X)
    base_g = add(A[:, :, 1].reshape(-1, 3))
    for i in range(N):
        body.append(f"g support_{i}")
        for j in range(M - 1):
            body.append(f"f {base_x + j} {base_g + j * N + i} {base_g + (j + 1) * N + i} {base_x + j + 1}")
    counts = {"axes": M * N, "patch_quads": N * (M - 1)}
    for name, boxes in (("edge_beams", edge_beams(directrix, vertices, beam_width, beam_height)),
                        ("axis_beams", axis_beams(directrix, vertices, beam_width, beam_height))):
        flat = boxes.reshape(-1, 8, 3)
        b0 = add(flat.reshape(-1, 3))
        body.append(f"g {name}")
        for k in range(len(flat)):
            for f in _BOX_FACES:
                body.append("f " + " ".join(str(b0 + 8 * k + v) for v in f))
        counts[name] = len(flat)
    P = np.concatenate(points)
    lines += ["v " + " ".join(format_float(c, precision) for c in p) for p in P]
    with atomic_write(path) as f:
        f.write("\n".join(lines + body) + "\n")
    return counts
