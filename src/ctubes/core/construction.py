"""The discrete C-tube construction: Algorithm 1, eqs. (1)-(3).

Each gluing-curve vertex ``G[j, i]`` follows from ``G[j-1, i]`` by intersecting
construction plane ``(X[j], P[j, i])`` with the line from ``G[j-1, i]`` towards the
cone apex that the scale mapping of section 3.3.3 places on the line of
directrix edge ``j-1``. Consecutive gluing-curve edges therefore meet in one
point, and every quad of every strip is planar by construction.

Arrays use the layout ``vertices[j, i] = G_i(t_j)``: shape ``(M, N, 3)``.

:func:`construct_jax` is the pure, jittable JAX kernel used by the optimizer;
:func:`construct` is the checked numpy entry point.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ctubes import _jax  # noqa: F401  (float64)
from ctubes._validate import as_float_array
from ctubes.core.mtube import bisector_normals, bisector_normals_jax, is_closed
from ctubes.errors import DegenerateConstructionError, InvalidInputError
from ctubes.tolerances import DEGENERATE_RTOL, OFF_PLANE_RTOL, TINY

__all__ = ["construct", "construct_jax", "DENOMINATOR_RTOL", "EDGE_IN_PLANE_RTOL"]

#: Relative size below which eq. (3)'s denominator ``V . P`` counts as zero.
DENOMINATOR_RTOL = 1e-8
#: |cos| between a plane normal and an incident directrix edge below which the plane contains the edge.
EDGE_IN_PLANE_RTOL = 1e-8


def _normalize(v):
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def _sweep(directrix, generatrix, plane_normals, apex, unroll: int):
    P = _normalize(plane_normals)

    def step(G, inputs):
        x_prev, x, p, a = inputs
        V = a * (G - x_prev) + x - G  # eq. (2)
        denom = jnp.sum(V * p, axis=-1)
        d = jnp.sum((x - G) * p, axis=-1) / denom  # eq. (3)
        G_next = G + d[:, None] * V  # eq. (1)
        cosine = denom / jnp.linalg.norm(V, axis=-1)
        return G_next, (G_next, cosine)

    xs = (directrix[:-1], directrix[1:], P[1:], apex[1:])
    _, (G, cosine) = jax.lax.scan(step, generatrix, xs, unroll=unroll)
    return jnp.concatenate([generatrix[None], G], axis=0), cosine


def construct_jax(directrix, generatrix, plane_normals, apex, unroll: int = 4):
    """Gluing curves of a discrete C-tube (Algorithm 1), pure JAX.

    No checks are made: use :func:`construct` for validated input. Differentiable
    with respect to every argument.

    Parameters
    ----------
    directrix : (M, 3) float array
    generatrix : (N, 3) float array
        First cross-section, vertex ``i`` lying in plane ``(directrix[0], plane_normals[0, i])``.
    plane_normals : (M, 3) or (M, N, 3) float array
        Construction-plane normals, one per directrix vertex or one per gluing-curve
        vertex; they need not be unit vectors.
    apex : (M,) float array
        Apex-locating values; ``apex[j]`` serves the step from ``j-1`` to ``j``.
    unroll : int
        Scan unrolling, a speed knob only.

    Returns
    -------
    (M, N, 3) jax array
    """
    vertices, _ = _sweep(directrix, generatrix, plane_normals, apex, unroll)
    return vertices


def _checked_sweep(X, G0, P, a, closed: bool | None, shared: bool):
    """The sweep and every input check in one compiled call: the vertices, the denominators' cosines and
    one flag per check (True: passed), in the order :func:`construct` reports failures.

    Only the flags cross to the host on success; a failed check is located by the numpy check functions,
    whose messages name ``j`` and ``i``.
    """
    E = X[1:] - X[:-1]
    lengths = jnp.linalg.norm(E, axis=1)
    scale = jnp.maximum(jnp.max(jnp.max(X, axis=0) - jnp.min(X, axis=0)), np.finfo(float).tiny)
    edges_ok = jnp.all(lengths > DEGENERATE_RTOL * scale)
    T = E / lengths[:, None]
    reversal_ok = jnp.bool_(True)
    if P is None:
        reversal_ok = jnp.all(jnp.linalg.norm(T[:-1] + T[1:], axis=1) >= 1e-8)
        P = bisector_normals_jax(X, closed)
    norms = jnp.linalg.norm(P, axis=-1)
    normals_ok = jnp.all(norms > TINY)
    P = P / norms[..., None]
    Pb = P[:, None, :] if shared else P  # (M, 1 or N, 3): shared normals are not copied N times
    cos_in = jnp.abs(jnp.sum(Pb[1:] * T[:, None, :], axis=-1))
    cos_out = jnp.abs(jnp.sum(Pb[:-1] * T[:, None, :], axis=-1))
    planes_ok = jnp.all(cos_in >= EDGE_IN_PLANE_RTOL) & jnp.all(cos_out >= EDGE_IN_PLANE_RTOL)
    size = jnp.maximum(jnp.maximum(jnp.max(jnp.max(G0, axis=0) - jnp.min(G0, axis=0)),
                                   jnp.max(jnp.linalg.norm(G0 - X[0], axis=1))), TINY)
    off = jnp.abs(jnp.sum((G0 - X[0]) * Pb[0], axis=-1)) / size
    on_plane_ok = jnp.all(off <= OFF_PLANE_RTOL)
    P_full = jnp.broadcast_to(Pb, (X.shape[0], G0.shape[0], 3))
    vertices, cosine = _sweep(X, G0, P_full, a, unroll=4)
    sweep_ok = jnp.all(jnp.abs(cosine) >= DENOMINATOR_RTOL) & jnp.all(jnp.isfinite(vertices))
    flags = jnp.stack([edges_ok, reversal_ok, normals_ok, planes_ok, on_plane_ok, sweep_ok])
    return vertices, cosine, flags


_construct_checked = jax.jit(_checked_sweep, static_argnames=("closed", "shared"))


def construct(directrix, generatrix, plane_normals=None, apex=None) -> np.ndarray:
    """Build a discrete C-tube from its four inputs (Algorithm 1).

    Parameters
    ----------
    directrix : (M, 3) float array
        Polyline ``X``; a closed directrix repeats its first vertex at the end.
    generatrix : (N, 3) float array
        First cross-section ``G[0]``; vertex ``i`` must lie in its first construction plane.
    plane_normals : (M, 3) or (M, N, 3) float array, optional
        One normal per directrix vertex (planar cross-sections) or per gluing-curve
        vertex (non-planar cross-sections, Fig. 10). Normalized here. Defaults to the
        M-tube's bisecting planes (:func:`ctubes.bisector_normals`).
    apex : (M,) float array, optional
        Apex-locating function, ``apex[j]`` used for the step ``j-1 -> j`` (``apex[0]``
        unused). Defaults to ones (cylindrical support of the strips, as in M-tubes).

    Returns
    -------
    vertices : (M, N, 3) float array
        ``vertices[j, i]`` is gluing-curve vertex ``G_i(t_j)``.

    Raises
    ------
    InvalidInputError
        Wrong shapes, NaN or inf.
    DegenerateConstructionError
        Zero-length directrix edges, a construction plane containing an incident
        directrix edge, a generatrix vertex off its plane, or eq. (3)'s denominator
        near zero; the message names ``j``, ``i`` and the reason.

    Examples
    --------
    A straight directrix with bisecting planes sweeps a prism:

    >>> import numpy as np
    >>> X = np.c_[np.zeros(5), np.zeros(5), np.linspace(0, 1, 5)]
    >>> G0 = np.array([[1.0, 0, 0], [0, 1, 0], [-1, 0, 0]])
    >>> V = construct(X, G0)
    >>> V.shape
    (5, 3, 3)
    >>> bool(np.allclose(V[-1], G0 + [0, 0, 1]))
    True
    """
    X = as_float_array("directrix", directrix, ("M", 3), min_sizes={0: 2})
    G0 = as_float_array("generatrix", generatrix, ("N", 3), min_sizes={0: 2})
    M, N = X.shape[0], G0.shape[0]
    P = None
    if plane_normals is not None:
        P = np.asarray(plane_normals, dtype=float)
        if P.shape not in {(M, 3), (M, N, 3)}:
            raise InvalidInputError(f"plane_normals: expected shape ({M}, 3) or ({M}, {N}, 3) for M={M}, "
                                    f"N={N}, received {P.shape}")
        P = as_float_array("plane_normals", P, P.shape)
    a = np.ones(M) if apex is None else as_float_array("apex", apex, (M,))
    shared = P is None or P.ndim == 2
    closed = is_closed(X) if P is None else None
    # read-only views of JAX arrays (np.asarray of one) cost 3 ms more at (10001, 8) to pass than owned copies
    X, G0, P, a = (v if v is None or v.flags.writeable else v.copy() for v in (X, G0, P, a))
    vertices, cosine, flags = _construct_checked(X, G0, P, a, closed=closed, shared=shared)
    vertices = np.asarray(vertices)
    if not np.asarray(flags).all():
        _explain_failure(X, G0, P, np.asarray(cosine), vertices)
    return vertices


def _explain_failure(X, G0, P, cosine, vertices) -> None:
    """Raise the error of the first failed check (numpy, in the order of the checks)."""
    _check_edges(X)
    if P is None:
        P = bisector_normals(X)  # raises on a reversal
    M, N = X.shape[0], G0.shape[0]
    P_full = np.broadcast_to(P[:, None, :] if P.ndim == 2 else P, (M, N, 3))
    P_unit = _unit_normals(P_full, shared=P.ndim == 2)
    _check_planes(X, G0, P_unit, shared=P.ndim == 2)
    _check_denominators(cosine, vertices)


def _check_edges(X: np.ndarray) -> None:
    lengths = np.linalg.norm(np.diff(X, axis=0), axis=1)
    scale = max(float(np.ptp(X, axis=0).max()), np.finfo(float).tiny)
    bad = np.flatnonzero(lengths <= DEGENERATE_RTOL * scale)
    if bad.size:
        j = int(bad[0])
        raise DegenerateConstructionError(
            f"directrix edge from vertex {j} to {j + 1} has zero length ({lengths[j]:.3g}); "
            "remove repeated points", j=j)


def _unit_normals(P: np.ndarray, shared: bool) -> np.ndarray:
    norms = np.linalg.norm(P, axis=-1)
    bad = np.argwhere(norms <= TINY)
    if bad.size:
        j, i = (int(v) for v in bad[0])
        raise DegenerateConstructionError("plane normal is the zero vector", j=j, i=None if shared else i)
    return P / norms[..., None]


def _check_planes(X, G0, P, shared: bool) -> None:
    M = X.shape[0]
    E = np.diff(X, axis=0)
    T = E / np.linalg.norm(E, axis=1, keepdims=True)
    checks = [(np.abs(np.einsum("jik,jk->ji", P[1:], T)), 1, "incoming edge (from vertex j-1)")]
    checks.append((np.abs(np.einsum("jik,jk->ji", P[:-1], T)), 0, "outgoing edge (to vertex j+1)"))
    for cos, offset, which in checks:
        bad = np.argwhere(cos < EDGE_IN_PLANE_RTOL)
        if bad.size:
            jj, i = (int(v) for v in bad[0])
            j = jj + offset
            raise DegenerateConstructionError(
                f"construction plane contains its {which} (|cos| between plane normal and edge = "
                f"{cos[jj, i]:.2e}); section 3.2 requires P . (X[j] - X[j-1]) != 0 and "
                "P . (X[j+1] - X[j]) != 0", j=j, i=None if shared else i)
    del M
    size = max(float(np.ptp(G0, axis=0).max()), float(np.linalg.norm(G0 - X[0], axis=1).max()), TINY)
    off = np.abs(np.einsum("ik,ik->i", G0 - X[0], P[0])) / size
    bad = np.flatnonzero(off > OFF_PLANE_RTOL)
    if bad.size:
        i = int(bad[0])
        raise DegenerateConstructionError(
            f"generatrix vertex is off its first construction plane by {off[i]:.2e} (relative); "
            "place it with ctubes.place_generatrix, which projects onto the plane", j=0, i=i)


def _check_denominators(cosine: np.ndarray, vertices: np.ndarray) -> None:
    bad = np.argwhere(~(np.abs(cosine) >= DENOMINATOR_RTOL))  # also catches NaN
    if bad.size:
        jj, i = (int(v) for v in bad[0])
        raise DegenerateConstructionError(
            f"eq. (3) denominator V . P is {cosine[jj, i]:.2e} relative to |V|: the line from the "
            "previous gluing-curve vertex towards the cone apex is (nearly) parallel to construction "
            "plane j (Fig. 7): the cone apex lies on or near the directrix, or the plane normal "
            "deviates too far from the directrix tangent", j=jj + 1, i=i)
    nonfinite = np.argwhere(~np.isfinite(vertices).all(axis=-1))
    if nonfinite.size:
        j, i = (int(v) for v in nonfinite[0])
        raise DegenerateConstructionError("construction produced a non-finite vertex", j=j, i=i)
