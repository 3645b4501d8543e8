"""Measures of a tube: planarity, closure (eqs. (6), (7)), gluing-edge lengths (eq. (8)).

The closure and edge functions compute with ``jax.numpy`` when given a JAX array (so they trace and
differentiate) and with numpy otherwise: a tube's metrics cost no JAX dispatch or compile.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ctubes import _jax  # noqa: F401
from ctubes.core.faces import edge_strips, strip_edges, strip_faces
from ctubes.errors import InvalidInputError
from ctubes.tolerances import TINY

__all__ = [
    "bounding_box_diagonal", "chamfer_squared", "closure_chamfer", "closure_error", "closure_exact", "closure_report",
    "max_quad_nonplanarity", "narrowest_strip", "quad_nonplanarity",
    "signed_gluing_edge_lengths", "strip_edges", "strip_faces", "strips",
]


def _xp(*arrays):
    """``jax.numpy`` if any of ``arrays`` is a JAX array (or a tracer), else numpy."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def strips(vertices, closed_generatrix: bool = True) -> np.ndarray:
    """The developable strips as pairs of gluing curves.

    Parameters
    ----------
    vertices : (M, N, 3) float array
    closed_generatrix : bool

    Returns
    -------
    (S, M, 2, 3) float array, ``S = N`` for a closed generatrix and ``N - 1`` for an
    open one; ``strips[s, j]`` is the ruling ``(G[j, s], G[j, s + 1])``.
    """
    V = _vertices(vertices)
    return edge_strips(V, strip_edges(V.shape[1], closed_generatrix))


def quad_nonplanarity(quads) -> np.ndarray:
    """Non-planarity of quads: distance between the diagonals over their mean length.

    The measure of Pottmann et al. 2008 used in Fig. 11.

    Parameters
    ----------
    quads : (F, 4, 3) float array

    Returns
    -------
    (F,) float array, 0 for planar quads.

    Examples
    --------
    >>> q = np.array([[[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
    ...               [[0.0, 0, 0], [1, 0, 0], [1, 1, 1], [0, 1, 0]]])
    >>> np.round(quad_nonplanarity(q), 4).tolist()
    [0.0, 0.2595]
    """
    q = np.asarray(quads, dtype=float)
    if q.ndim != 3 or q.shape[1:] != (4, 3):
        raise InvalidInputError(f"quads: expected shape (F, 4, 3), received {q.shape}")
    d1 = q[:, 2] - q[:, 0]
    d2 = q[:, 3] - q[:, 1]
    n = np.cross(d1, d2)
    nn = np.linalg.norm(n, axis=1)
    mean = 0.5 * (np.linalg.norm(d1, axis=1) + np.linalg.norm(d2, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = np.abs(np.einsum("fk,fk->f", q[:, 1] - q[:, 0], n)) / nn
    # Parallel diagonals only occur in degenerate quads, which lie in a plane anyway.
    dist = np.where(nn > TINY, dist, 0.0)
    return dist / np.maximum(mean, TINY)


def max_quad_nonplanarity(vertices, closed_generatrix: bool = True) -> float:
    """Largest :func:`quad_nonplanarity` over every quad of every strip.

    Parameters
    ----------
    vertices : (M, N, 3) float array
    closed_generatrix : bool

    Returns
    -------
    float
    """
    V = _vertices(vertices)
    M, N, _ = V.shape
    faces, _ = strip_faces(M, N, closed_generatrix)
    return float(quad_nonplanarity(V.reshape(-1, 3)[faces]).max())


def signed_gluing_edge_lengths(vertices, directrix):
    """Signed lengths ``l[j, i]`` of eq. (8): negative where a gluing edge runs against the directrix.

    Parameters
    ----------
    vertices : (M, N, 3) array
    directrix : (M, 3) array

    Returns
    -------
    (M - 1, N) array (jax if the inputs are jax arrays)

    Examples
    --------
    >>> X = np.c_[np.zeros(3), np.zeros(3), [0.0, 1.0, 0.5]]        # the directrix goes up, then down
    >>> G = np.array([[[1.0, 0, 0]], [[1.0, 0, 1]], [[1.0, 0, 1.5]]])  # the gluing curve goes up twice
    >>> signed_gluing_edge_lengths(G, X).tolist()
    [[1.0], [-0.5]]
    """
    xp = _xp(vertices, directrix)
    vertices, directrix = xp.asarray(vertices), xp.asarray(directrix)
    E = vertices[1:] - vertices[:-1]
    lengths = xp.linalg.norm(E, axis=-1)
    T = directrix[1:] - directrix[:-1]
    sign = xp.sign(xp.sum(E * T[:, None, :], axis=-1))
    return sign * lengths


def bounding_box_diagonal(points):
    """Length of the bounding-box diagonal of ``points (..., 3)``: the B and D of eqs. (5)-(7)."""
    xp = _xp(points)
    p = xp.asarray(points).reshape(-1, points.shape[-1])
    return xp.linalg.norm(xp.max(p, axis=0) - xp.min(p, axis=0))


def chamfer_squared(A, B):
    """Symmetric squared chamfer distance ``d(A, B) = d_C(A, B) + d_C(B, A)`` of section 4.3.2."""
    xp = _xp(A, B)
    A, B = xp.asarray(A), xp.asarray(B)
    D2 = xp.sum((A[:, None, :] - B[None, :, :]) ** 2, axis=-1)
    return xp.mean(xp.min(D2, axis=1)) + xp.mean(xp.min(D2, axis=0))


def closure_chamfer(vertices, D=None):
    """Closure up to cyclic permutation, eq. (6): ``d(G[0], G[-1]) / (2 D^2)``."""
    D = bounding_box_diagonal(vertices[0]) if D is None else D
    return chamfer_squared(vertices[0], vertices[-1]) / (2.0 * D**2)


def closure_exact(vertices, shift: int = 0, D=None):
    """Exact closure, eq. (7), with vertex ``i`` of the last cross-section meeting vertex ``i + shift`` of the first.

    ``shift = 0`` is eq. (7) itself; ``shift = k`` selects the defect angle ``2 pi k / N``
    for a regular N-gon.
    """
    xp = _xp(vertices, D)
    D = bounding_box_diagonal(vertices[0]) if D is None else D
    first = xp.roll(vertices[0], -shift, axis=0)
    N = vertices.shape[1]
    return xp.sum((first - vertices[-1]) ** 2) / (2.0 * N * D**2)


def closure_report(vertices) -> dict:
    """Closure of a tube's ends with the best cyclic shift.

    Parameters
    ----------
    vertices : (M, N, 3) float array

    Returns
    -------
    dict
        ``chamfer`` (eq. (6)), ``exact`` (eq. (7), shift 0), ``best_shift`` (the ``k`` with
        the smallest eq. (7) value), ``exact_best`` (eq. (7) at that shift) and
        ``closure_error``: the largest distance between a vertex of the last
        cross-section and its partner at the best shift, over the bounding-box
        diagonal ``D`` of the first.
    """
    V = _vertices(vertices)
    N = V.shape[1]
    D = float(bounding_box_diagonal(V[0]))
    values = [float(closure_exact(V, k, D)) for k in range(N)]
    k = int(np.argmin(values))
    return {
        "chamfer": float(closure_chamfer(V, D)),
        "exact": values[0],
        "best_shift": k,
        "exact_best": values[k],
        "closure_error": closure_error(V, k),
    }


def closure_error(vertices, shift: int = 0) -> float:
    """Largest distance between ``G[-1, i]`` and ``G[0, i + shift]``, over the first cross-section's diagonal."""
    V = _vertices(vertices)
    D = float(bounding_box_diagonal(V[0]))
    return float(np.linalg.norm(np.roll(V[0], -shift, axis=0) - V[-1], axis=1).max() / D)


def _vertices(vertices) -> np.ndarray:
    V = np.asarray(vertices, dtype=float)
    if V.ndim != 3 or V.shape[2] != 3 or V.shape[0] < 2 or V.shape[1] < 2:
        raise InvalidInputError(f"vertices: expected shape (M, N, 3) with M, N >= 2, received {V.shape}")
    return V


def narrowest_strip(tube) -> float:
    """The shortest ruling of ``tube`` (the narrowest place of any of its strips), in model units.

    >>> import ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("circle", 8), 41, closed=True)
    >>> side = 0.1 * 2 ** 0.5                      # of the square of circumradius 0.1
    >>> bool(side <= narrowest_strip(ctubes.build_tube(X, ctubes.regular_polygon(4, 0.1))) < 1.01 * side)
    True
    """
    strips = np.asarray(tube.strips())
    return float(np.linalg.norm(strips[:, :, 1] - strips[:, :, 0], axis=-1).min())

