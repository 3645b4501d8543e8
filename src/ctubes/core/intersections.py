"""Self-intersection check between non-adjacent quads of one tube or of several tubes.

Quads that share a vertex (after welding coincident points) are adjacent and never
reported. Every other pair of quads is tested exactly, in three phases:

1. broad phase: a uniform spatial hash of the quads' axis-aligned boxes gives the
   pairs whose boxes overlap;
2. separating-plane phase: a pair is rejected when one quad lies strictly on one side
   of the other's plane (the quads of a C-tube are planar, so this rejects almost
   every pair of neighbouring quads on a smooth strip);
3. narrow phase: two planar polygons meet in a segment whose ends are boundary points
   of one lying in the other (each quad is split into two triangles along its 0-2
   diagonal); a pair is reported when that segment is longer than the tolerance and
   runs through the interior of one quad, so quads that only touch are not.

Quad indices follow :func:`ctubes.core.metrics.strip_faces`: quad ``s * (M - 1) + j`` is
the quad of strip ``s`` between cross-sections ``j`` and ``j + 1``.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ctubes.core.metrics import strip_faces
from ctubes.errors import InvalidInputError
from ctubes.tolerances import TINY

__all__ = ["quad_location", "quad_mesh_intersections", "self_intersections", "tube_intersections"]

#: Largest number of (box, cell) incidences the broad phase creates before it coarsens its grid.
_MAX_INCIDENCES = 4_000_000


def _weld(points: np.ndarray, tol: float) -> np.ndarray:
    """Id per point; points closer than ``tol`` (transitively) share an id."""
    n = len(points)
    if tol <= 0 or n == 0:
        return np.arange(n)
    pairs = cKDTree(points).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return np.arange(n)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels


def _candidate_pairs(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Pairs ``(a, b)``, ``a < b``, of boxes ``[lo, hi]`` that overlap: (P, 2) int array."""
    F = len(lo)
    if F < 2:
        return np.empty((0, 2), dtype=np.int64)
    extent = hi - lo
    size = max(float(np.percentile(extent.max(axis=1), 75)), TINY)
    while True:
        cmin = np.floor(lo / size).astype(np.int64)
        cmax = np.floor(hi / size).astype(np.int64)
        span = cmax - cmin + 1
        count = span.prod(axis=1)
        if count.sum() <= _MAX_INCIDENCES:
            break
        size *= 1.5
    box = np.repeat(np.arange(F), count)
    # Local offset of each incidence within its box's block of cells.
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    sx, sy = span[box, 0], span[box, 1]
    cell = cmin[box] + np.stack([local % sx, (local // sx) % sy, local // (sx * sy)], axis=1)
    origin = cell.min(axis=0)
    cell -= origin
    dims = cell.max(axis=0) + 1
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(key, kind="stable")
    key, box = key[order], box[order]
    # For each incidence, the incidences after it in the same cell.
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    ends = np.r_[starts[1:], len(key)]
    group_end = np.repeat(ends, ends - starts)
    after = group_end - np.arange(len(key)) - 1
    first = np.repeat(np.arange(len(key)), after)
    offset = np.arange(after.sum()) - np.repeat(np.cumsum(after) - after, after)
    a, b = box[first], box[first + 1 + offset]
    overlap = np.all((lo[a] <= hi[b]) & (lo[b] <= hi[a]), axis=1)
    a, b, first = a[overlap], b[overlap], first[overlap]
    # Report each pair once: in the cell holding the lower corner of the boxes' intersection.
    ref = np.floor(np.maximum(lo[a], lo[b]) / size).astype(np.int64) - origin
    ref_key = (ref[:, 0] * dims[1] + ref[:, 1]) * dims[2] + ref[:, 2]
    once = ref_key == key[first]
    a, b = a[once], b[once]
    return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)


def _separated(qa: np.ndarray, qb: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """True where all of ``qb`` lies strictly on one side of the plane of ``qa`` (shapes (P, 4, 3))."""
    n = np.cross(qa[:, 2] - qa[:, 0], qa[:, 3] - qa[:, 1])
    nn = np.linalg.norm(n, axis=1)
    n = n / np.maximum(nn, TINY)[:, None]
    d = np.einsum("pvk,pk->pv", qb - qa[:, :1], n)
    sep = (d > eps[:, None]).all(axis=1) | (d < -eps[:, None]).all(axis=1)
    return sep & (nn > TINY)


_TRIANGLES = ((0, 1, 2), (0, 2, 3))
_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0))


def _inside_triangle(X, A, B, C, n, tol):
    w0 = np.einsum("pk,pk->p", np.cross(B - X, C - X), n)
    w1 = np.einsum("pk,pk->p", np.cross(C - X, A - X), n)
    w2 = np.einsum("pk,pk->p", np.cross(A - X, B - X), n)
    return (w0 > -tol) & (w1 > -tol) & (w2 > -tol)


def _edge_hits(qa: np.ndarray, qb: np.ndarray, eps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points of quad ``qa``'s boundary lying in quad ``qb`` (boundary included): ``(P, 16, 3)`` and a mask.

    Edges crossing ``qb``'s plane contribute their crossing point, vertices lying in it
    (within ``eps``) themselves.
    """
    points, valid = [], []
    for t in _TRIANGLES:
        A, B, C = qb[:, t[0]], qb[:, t[1]], qb[:, t[2]]
        n = np.cross(B - A, C - A)
        area2 = np.linalg.norm(n, axis=1)
        ok = area2 > TINY
        n = n / np.maximum(area2, TINY)[:, None]
        tol = eps * np.sqrt(area2)
        dist = np.einsum("pvk,pk->pv", qa - A[:, None, :], n)
        for e0, e1 in _EDGES:
            P, Q = qa[:, e0], qa[:, e1]
            dp, dq = dist[:, e0], dist[:, e1]
            crosses = ((dp > eps) & (dq < -eps)) | ((dp < -eps) & (dq > eps))
            s = dp / np.where(crosses, dp - dq, 1.0)
            X = P + s[:, None] * (Q - P)
            points.append(X)
            valid.append(crosses & _inside_triangle(X, A, B, C, n, tol) & ok)
        for v in range(4):
            X = qa[:, v]
            points.append(X)
            valid.append((np.abs(dist[:, v]) <= eps) & _inside_triangle(X, A, B, C, n, tol) & ok)
    return np.stack(points, axis=1), np.stack(valid, axis=1)


def _strictly_inside(X: np.ndarray, q: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """``X`` lies in quad ``q`` farther than ``eps`` from its boundary."""
    inside = np.zeros(len(X), dtype=bool)
    for t in _TRIANGLES:
        A, B, C = q[:, t[0]], q[:, t[1]], q[:, t[2]]
        n = np.cross(B - A, C - A)
        area2 = np.linalg.norm(n, axis=1)
        n = n / np.maximum(area2, TINY)[:, None]
        inside |= _inside_triangle(X, A, B, C, n, eps * np.sqrt(area2)) & (area2 > TINY)
    gap = np.full(len(X), np.inf)
    for e0, e1 in _EDGES:
        P, E = q[:, e0], q[:, e1] - q[:, e0]
        u = np.clip(np.einsum("pk,pk->p", X - P, E) / np.maximum(np.einsum("pk,pk->p", E, E), TINY), 0, 1)
        gap = np.minimum(gap, np.linalg.norm(X - P - u[:, None] * E, axis=1))
    return inside & (gap > eps)


def _penetrate(qa: np.ndarray, qb: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """True where two (non-coplanar, planar) quads share a segment through the interior of one of them.

    The quads' common points lie on the line where their planes meet, and the ends of
    that segment are boundary points of one quad lying in the other. The segment must be
    longer than ``eps`` and its midpoint interior to one quad: so quads touching in a
    point (the rulings on either side of an open seam) or along both boundaries are not
    reported, while strips crossing along whole quads (a network generatrix whose edges
    cross) are, although their common segment ends on the quads' boundaries.
    """
    pa, va = _edge_hits(qa, qb, eps)
    pb, vb = _edge_hits(qb, qa, eps)
    pts, valid = np.concatenate([pa, pb], axis=1), np.concatenate([va, vb], axis=1)
    direction = np.cross(np.cross(qa[:, 2] - qa[:, 0], qa[:, 3] - qa[:, 1]),
                         np.cross(qb[:, 2] - qb[:, 0], qb[:, 3] - qb[:, 1]))
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), TINY)
    proj = np.einsum("pvk,pk->pv", pts, direction)
    k_hi = np.argmax(np.where(valid, proj, -np.inf), axis=1)
    k_lo = np.argmin(np.where(valid, proj, np.inf), axis=1)
    rows = np.arange(len(pts))
    length = np.where(valid.any(axis=1), proj[rows, k_hi] - proj[rows, k_lo], 0.0)
    mid = 0.5 * (pts[rows, k_hi] + pts[rows, k_lo])
    return (length > eps) & (_strictly_inside(mid, qa, eps) | _strictly_inside(mid, qb, eps))


def quad_mesh_intersections(points, quads, *, weld_tol: float = 1e-9, tol: float = 1e-12,
                            adjacency_ids=None) -> np.ndarray:
    """Pairs of non-adjacent quads of a quad mesh that intersect.

    Parameters
    ----------
    points : (V, 3) float array
    quads : (F, 4) int array
        Vertex indices; quads are assumed (nearly) planar.
    weld_tol : float
        Points closer than ``weld_tol`` times the bounding-box diagonal count as one
        vertex when deciding adjacency (a closed tube's seam, touching tube ends).
    tol : float
        Length of the common segment, relative to the bounding-box diagonal, below which
        quads only touch and are not reported; also the tolerance of the crossing tests.
    adjacency_ids : (V,) int array, optional
        Vertex ids for adjacency; points with equal ids count as one vertex (combined
        with welding).

    Returns
    -------
    (P, 2) int array
        Sorted pairs ``(a, b)``, ``a < b``, of intersecting quads that share no vertex.

    Examples
    --------
    Two squares crossing each other, and a third far away:

    >>> import numpy as np
    >>> pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
    ...                 [.5, .5, -1], [.5, .5, 1], [.5, -.5, 1], [.5, -.5, -1],
    ...                 [5, 5, 5], [6, 5, 5], [6, 6, 5], [5, 6, 5]], float)
    >>> quad_mesh_intersections(pts, [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]]).tolist()
    [[0, 1]]
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InvalidInputError(f"points: expected shape (V, 3), received {pts.shape}")
    F = np.asarray(quads)
    if F.ndim != 2 or F.shape[1] != 4 or not np.issubdtype(F.dtype, np.integer):
        raise InvalidInputError(f"quads: expected an int array of shape (F, 4), received {F.dtype} {F.shape}")
    if F.size and (F.min() < 0 or F.max() >= len(pts)):
        raise InvalidInputError(f"quads: indices must lie in [0, {len(pts)}), received range "
                                f"[{F.min()}, {F.max()}]")
    if not np.isfinite(pts).all():
        raise InvalidInputError("points: every coordinate must be finite")
    if len(F) < 2:
        return np.empty((0, 2), dtype=np.int64)
    diag = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) or 1.0
    ids = _weld(pts, weld_tol * diag)
    if adjacency_ids is not None:
        extra = np.asarray(adjacency_ids)
        if extra.shape != (len(pts),):
            raise InvalidInputError(f"adjacency_ids: expected shape ({len(pts)},), received {extra.shape}")
        n = len(pts)
        # Points, weld classes and given ids as one graph: a point joins its weld class and its id.
        rows = np.r_[np.arange(n), np.arange(n)]
        cols = np.r_[n + ids, 2 * n + extra]
        size = 2 * n + int(extra.max()) + 1
        graph = coo_matrix((np.ones(2 * n), (rows, cols)), shape=(size, size))
        _, labels = connected_components(graph, directed=False)
        ids = labels[: len(pts)]
    Q = pts[F]
    eps_abs = tol * diag
    pairs = _candidate_pairs(Q.min(axis=1) - eps_abs, Q.max(axis=1) + eps_abs)
    if len(pairs) == 0:
        return pairs
    fid = ids[F]
    a, b = pairs[:, 0], pairs[:, 1]
    shared = (fid[a][:, :, None] == fid[b][:, None, :]).any(axis=(1, 2))
    a, b = a[~shared], b[~shared]
    eps = np.full(len(a), eps_abs)
    keep = ~(_separated(Q[a], Q[b], eps) | _separated(Q[b], Q[a], eps))
    a, b, eps = a[keep], b[keep], eps[keep]
    hit = _penetrate(Q[a], Q[b], eps)
    out = np.stack([a[hit], b[hit]], axis=1)
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def _tube_arrays(tube, closed_generatrix):
    """Vertices ``(M, N, 3)`` and quad faces of a Tube, a NetworkTube or an array."""
    if hasattr(tube, "vertices"):
        V = np.asarray(tube.vertices, dtype=float)
        if hasattr(tube, "edges"):  # a line-network generatrix (ctubes.variants.line_network)
            faces = tube.faces()[0]
        else:
            closed = tube.closed_generatrix if closed_generatrix is None else bool(closed_generatrix)
            faces = strip_faces(V.shape[0], V.shape[1], closed)[0]
    else:
        V = np.asarray(tube, dtype=float)
        if closed_generatrix is None:
            raise InvalidInputError("closed_generatrix: required when the tube is given as an (M, N, 3) array")
        if V.ndim != 3 or V.shape[2] != 3 or V.shape[0] < 2 or V.shape[1] < 2:
            raise InvalidInputError(f"vertices: expected shape (M, N, 3) with M, N >= 2, received {V.shape}")
        faces = strip_faces(V.shape[0], V.shape[1], bool(closed_generatrix))[0]
    if V.ndim != 3 or V.shape[2] != 3 or V.shape[0] < 2 or V.shape[1] < 2:
        raise InvalidInputError(f"vertices: expected shape (M, N, 3) with M, N >= 2, received {V.shape}")
    return V, faces


def _seam_ids(V: np.ndarray, seam_tol: float) -> np.ndarray:
    """Vertex ids that identify the last cross-section with the first one (best cyclic shift)."""
    M, N, _ = V.shape
    ids = np.arange(M * N).reshape(M, N)
    scale = float(np.linalg.norm(V.reshape(-1, 3).max(axis=0) - V.reshape(-1, 3).min(axis=0))) or 1.0
    errors = [np.abs(np.roll(V[0], -k, axis=0) - V[-1]).max() for k in range(N)]
    k = int(np.argmin(errors))
    if errors[k] <= seam_tol * scale:
        ids[-1] = np.roll(ids[0], -k)
    return ids.ravel()


def self_intersections(tube, closed_generatrix: bool | None = None, *, seam_tol: float = 1e-3,
                       weld_tol: float = 1e-9, tol: float = 1e-12) -> list[tuple[int, int]]:
    """Pairs of non-adjacent quads of one tube that intersect.

    Parameters
    ----------
    tube : Tube, NetworkTube or (M, N, 3) float array
        A :class:`ctubes.variants.line_network.NetworkTube` is checked with its graph's quads.
    closed_generatrix : bool, optional
        Required when ``tube`` is an array; overrides the Tube's flag otherwise.
    seam_tol : float
        When the last cross-section matches the first (up to a cyclic shift of its
        vertices) within ``seam_tol`` times the bounding-box diagonal, the two count
        as one, so the quads on either side of a closed tube's seam are adjacent.
    weld_tol, tol : float
        See :func:`quad_mesh_intersections`.

    Returns
    -------
    list of (int, int)
        Quad index pairs ``(a, b)``, ``a < b``, in :func:`ctubes.core.metrics.strip_faces`
        order (``strip * (M - 1) + j``; the same for a NetworkTube's ``faces()``); empty when
        the tube is free of intersections.

    Examples
    --------
    >>> import ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 199, closed=True)
    >>> self_intersections(ctubes.build_tube(X, ctubes.regular_polygon(4, 0.3)))
    []
    >>> len(self_intersections(ctubes.build_tube(X, ctubes.regular_polygon(4, 1.5)))) > 0
    True
    """
    V, faces = _tube_arrays(tube, closed_generatrix)
    ids = _seam_ids(V, seam_tol)
    pairs = quad_mesh_intersections(V.reshape(-1, 3), faces, weld_tol=weld_tol, tol=tol, adjacency_ids=ids)
    return [(int(a), int(b)) for a, b in pairs]


def tube_intersections(tubes, closed_generatrix=None, *, seam_tol: float = 1e-3, weld_tol: float = 1e-9,
                       tol: float = 1e-12) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Intersecting quad pairs within and between several tubes.

    Parameters
    ----------
    tubes : sequence of Tube or (M_k, N_k, 3) float arrays
    closed_generatrix : bool or sequence of bool, optional
        Required for array input.
    seam_tol, weld_tol, tol : float
        See :func:`self_intersections`; welding also makes touching tube ends adjacent.

    Returns
    -------
    list of ((tube_a, quad_a), (tube_b, quad_b))
        Sorted; quads indexed per tube as in :func:`self_intersections`.
    """
    tubes = list(tubes)
    if not tubes:
        return []
    flags = closed_generatrix if isinstance(closed_generatrix, list | tuple) else [closed_generatrix] * len(tubes)
    if len(flags) != len(tubes):
        raise InvalidInputError(f"closed_generatrix: expected {len(tubes)} flags, received {len(flags)}")
    pts, quads, owner, local, ids = [], [], [], [], []
    base = 0
    for k, (tube, flag) in enumerate(zip(tubes, flags, strict=True)):
        V, faces = _tube_arrays(tube, flag)
        M, N, _ = V.shape
        pts.append(V.reshape(-1, 3))
        quads.append(faces + base)
        ids.append(_seam_ids(V, seam_tol) + base)
        owner.append(np.full(len(faces), k))
        local.append(np.arange(len(faces)))
        base += M * N
    owner, local = np.concatenate(owner), np.concatenate(local)
    pairs = quad_mesh_intersections(np.concatenate(pts), np.concatenate(quads), weld_tol=weld_tol, tol=tol,
                                    adjacency_ids=np.concatenate(ids))
    out = [((int(owner[a]), int(local[a])), (int(owner[b]), int(local[b]))) for a, b in pairs]
    return sorted(out)


def quad_location(quad: int, M: int) -> tuple[int, int]:
    """``(strip, j)`` of a quad index in :func:`ctubes.core.metrics.strip_faces` order."""
    return int(quad) // (M - 1), int(quad) % (M - 1)
