"""The one face builder: which gluing curves bound each strip, and the quads the strips sweep.

A tube's generatrix is a graph on its ``N`` vertices: every edge ``(u, v)`` sweeps one developable
strip between gluing curves ``u`` and ``v``. For a polygon the edges are consecutive vertices
(:func:`strip_edges`); for a line network (Fig. 20) they are the graph's edges. Every mesh of a
tube (OBJ/PLY export, rendering, snapshots, metrics, intersections) numbers its quads as
:func:`edge_faces` does, so a quad index means the same strip and step everywhere.

>>> faces, strip = edge_faces(3, 3, strip_edges(3))
>>> faces[:2].tolist(), strip.tolist()
([[0, 1, 4, 3], [3, 4, 7, 6]], [0, 0, 1, 1, 2, 2])
"""

from __future__ import annotations

import numpy as np

from ctubes.errors import InvalidInputError

__all__ = ["edge_faces", "edge_strips", "edges_of", "strip_edges", "strip_faces", "strip_triangles", "validate_edges"]


def strip_edges(N: int, closed_generatrix: bool = True) -> np.ndarray:
    """The two gluing curves of every strip around an ``N``-gon generatrix: ``(S, 2)`` int array ``(s, s + 1)``.

    >>> strip_edges(3).tolist(), strip_edges(3, closed_generatrix=False).tolist()
    ([[0, 1], [1, 2], [2, 0]], [[0, 1], [1, 2]])
    """
    s = np.arange(N if closed_generatrix else N - 1)
    return np.stack([s, (s + 1) % N], axis=1)


def edges_of(tube) -> np.ndarray:
    """The generatrix edges ``(E, 2)`` of anything with ``vertices (M, N, 3)``.

    A :class:`ctubes.core.tube.SweptShape` (a tube, a line-network tube) carries them as
    ``generatrix_edges``; any other object is a polygon tube, closed unless its ``closed_generatrix``
    says otherwise.
    """
    edges = getattr(tube, "generatrix_edges", None)
    if edges is not None:
        return np.asarray(edges).reshape(-1, 2)
    return strip_edges(np.shape(tube.vertices)[1], bool(getattr(tube, "closed_generatrix", True)))


def validate_edges(edges, num_vertices: int) -> np.ndarray:
    """Check a generatrix graph's edge list.

    Parameters
    ----------
    edges : (E, 2) int array
    num_vertices : int

    Returns
    -------
    (E, 2) int64 array

    Raises
    ------
    InvalidInputError
        Wrong shape, an index out of range, a loop ``(u, u)`` or a repeated edge.
    """
    try:
        e = np.asarray(edges)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"edges: expected an (E, 2) int array, could not convert ({exc})") from None
    if e.ndim != 2 or e.shape[1] != 2 or e.shape[0] < 1:
        raise InvalidInputError(f"edges: expected shape (E, 2) with E >= 1, received {e.shape}")
    if not np.issubdtype(e.dtype, np.integer):
        if not (np.issubdtype(e.dtype, np.floating) and np.all(e == np.round(e))):
            raise InvalidInputError(f"edges: expected integer vertex indices, received dtype {e.dtype}")
    e = e.astype(np.int64)
    bad = np.argwhere((e < 0) | (e >= num_vertices))
    if bad.size:
        k = int(bad[0, 0])
        raise InvalidInputError(f"edges: edge {k} = {e[k].tolist()} refers to a vertex outside "
                                f"[0, {num_vertices})")
    loops = np.flatnonzero(e[:, 0] == e[:, 1])
    if loops.size:
        k = int(loops[0])
        raise InvalidInputError(f"edges: edge {k} = {e[k].tolist()} joins a vertex to itself")
    key = np.sort(e, axis=1)
    _, first, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    if (counts > 1).any():
        dup = key[first[np.argmax(counts > 1)]]
        raise InvalidInputError(f"edges: edge {dup.tolist()} is listed more than once")
    return e


def _quads(M: int, N: int, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u, v = e[:, :1], e[:, 1:]
    j = np.arange(M - 1)[None, :]
    faces = np.stack([j * N + u, j * N + v, (j + 1) * N + v, (j + 1) * N + u], axis=-1).reshape(-1, 4)
    return faces, np.repeat(np.arange(len(e)), M - 1)


def edge_faces(M: int, N: int, edges) -> tuple[np.ndarray, np.ndarray]:
    """Quads swept by the generatrix edges, as indices into ``vertices.reshape(-1, 3)``.

    Quad ``(e, j)`` is ``G[j, u], G[j, v], G[j+1, v], G[j+1, u]`` for edge ``e = (u, v)``: its normal
    points outward for a counter-clockwise closed polygon.

    Parameters
    ----------
    M : int
        Directrix vertices.
    N : int
        Generatrix vertices.
    edges : (E, 2) int array
        See :func:`validate_edges`.

    Returns
    -------
    faces : (E * (M - 1), 4) int array
        Grouped by edge (strip), then by ``j``.
    strip_of_face : (E * (M - 1),) int array

    Examples
    --------
    >>> faces, strip = edge_faces(3, 3, [[0, 1], [0, 2]])
    >>> faces.tolist(), strip.tolist()
    ([[0, 1, 4, 3], [3, 4, 7, 6], [0, 2, 5, 3], [3, 5, 8, 6]], [0, 0, 1, 1])
    """
    return _quads(M, N, validate_edges(edges, N))


def strip_faces(M: int, N: int, closed_generatrix: bool) -> tuple[np.ndarray, np.ndarray]:
    """:func:`edge_faces` of an ``N``-gon generatrix: strip ``i`` lies between gluing curves ``i`` and ``i + 1``.

    Returns
    -------
    faces : (S * (M - 1), 4) int array
        ``S = N`` strips for a closed generatrix, ``N - 1`` for an open one.
    strip_of_face : (S * (M - 1),) int array

    >>> faces, strip = strip_faces(3, 3, True)
    >>> faces[:2].tolist(), strip.tolist()
    ([[0, 1, 4, 3], [3, 4, 7, 6]], [0, 0, 1, 1, 2, 2])
    """
    return _quads(M, N, strip_edges(N, closed_generatrix))


def edge_strips(vertices, edges) -> np.ndarray:
    """The strips as ruling pairs: ``(E, M, 2, 3)``, ``[e, j] = (G[j, u], G[j, v])`` for edge ``e = (u, v)``.

    ``edge_strips(V, E).reshape(len(E), 2 * M, 3)`` is one vertex buffer per strip, rung ``j`` in rows
    ``2j`` (curve u) and ``2j + 1`` (curve v), which :func:`strip_triangles` triangulates; each
    ``strips[e]`` can be unrolled with :func:`ctubes.core.unroll.unroll_strip`.

    Parameters
    ----------
    vertices : (M, N, 3) float array
    edges : (E, 2) int array
    """
    V = np.asarray(vertices)
    if V.ndim != 3 or V.shape[2] != 3:
        raise InvalidInputError(f"vertices: expected shape (M, N, 3), received {V.shape}")
    e = validate_edges(edges, V.shape[1])
    return np.stack([V[:, e[:, 0]], V[:, e[:, 1]]], axis=2).transpose(1, 0, 2, 3)


def strip_triangles(M: int, flip: bool = False) -> np.ndarray:
    """Triangles of one strip's ``(2M, 3)`` vertex buffer (see :func:`edge_strips`): ``(2 (M - 1), 3)`` uint32.

    Quad ``j`` (rows ``2j, 2j+1, 2j+3, 2j+2``, the vertex order of :func:`edge_faces`) is split along the
    diagonal from ``2j`` to ``2j + 3``; ``flip`` reverses every triangle's orientation.

    >>> strip_triangles(2).tolist(), strip_triangles(2, flip=True).tolist()
    ([[0, 1, 3], [0, 3, 2]], [[0, 2, 3], [0, 3, 1]])
    """
    j = np.arange(M - 1, dtype=np.uint32)[:, None]
    a, b, c, d = 2 * j, 2 * j + 1, 2 * j + 3, 2 * j + 2
    if flip:
        b, d = d, b
    return np.concatenate([np.hstack([a, b, c]), np.hstack([a, c, d])], axis=0)
