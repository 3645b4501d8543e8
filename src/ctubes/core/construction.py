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

import functools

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


def _step(G, x_prev, x, p, a):
    """One step of Algorithm 1 for every vertex: ``(G_next, V, V . p)``, eqs. (1)-(3)."""
    V = a * (G - x_prev) + x - G  # eq. (2)
    denom = jnp.sum(V * p, axis=-1)
    d = jnp.sum((x - G) * p, axis=-1) / denom  # eq. (3)
    return G + d[..., None] * V, V, denom  # eq. (1)


def _sweep(directrix, generatrix, plane_normals, apex, unroll: int):
    """Vertices ``(M, N, 3)`` and eq. (3)'s cosines ``(M - 1, N)`` (autodiff through the scan)."""
    P = _normalize(plane_normals)

    def step(G, inputs):
        G_next, V, denom = _step(G, *inputs)
        return G_next, (G_next, denom / jnp.linalg.norm(V, axis=-1))

    xs = (directrix[:-1], directrix[1:], P[1:], apex[1:])
    _, (G, cosine) = jax.lax.scan(step, generatrix, xs, unroll=unroll)
    return jnp.concatenate([generatrix[None], G], axis=0), cosine


def _vertices(X, G0, P, a, unroll: int):
    """The sweep's vertices alone (unit normals ``P``)."""
    def step(G, inputs):
        G_next = _step(G, *inputs)[0]
        return G_next, G_next

    _, G = jax.lax.scan(step, G0, (X[:-1], X[1:], P[1:], a[1:]), unroll=unroll)
    return jnp.concatenate([G0[None], G], axis=0)


@functools.partial(jax.custom_vjp, nondiff_argnums=(4,))
def _vertices_adjoint(X, G0, P, a, unroll):
    return _vertices(X, G0, P, a, unroll)


def _vertices_fwd(X, G0, P, a, unroll):
    vertices = _vertices(X, G0, P, a, unroll)
    return vertices, (X, P, a, vertices)  # the vertices are the only residual: the rest is recomputed


def _vertices_bwd(unroll, residuals, g_vertices):
    """Exact adjoint of eqs. (1)-(3). With ``c = (g . V) / (V . p)`` for the cotangent ``g`` of ``G_next``:
    ``g_V = d (g - c p)``, ``g_G = g + (a - 1) g_V - c p``, ``g_x = sum_i (c p + g_V)``,
    ``g_x_prev = -a sum_i g_V``, ``g_p = c (x - G_next)``, ``g_a = sum_i g_V . (G - x_prev)``.

    Only the carried ``g_G`` is sequential: the scan computes it alone (a small loop body is several
    times faster on CPU than one writing every cotangent) and the rest is evaluated for all steps at once.
    """
    X, P, a, vertices = residuals
    shared = P.ndim == 2

    def step(g, inputs):
        G, x_prev, x, p, a_j, g_out = inputs
        _, V, denom = _step(G, x_prev, x, p, a_j)
        d = jnp.sum((x - G) * p, axis=-1) / denom
        c = jnp.sum(g * V, axis=-1) / denom
        g_V = d[:, None] * (g - c[:, None] * p)
        return g + (a_j - 1.0) * g_V - c[:, None] * p + g_out, g

    xs = (vertices[:-1], X[:-1], X[1:], P[1:], a[1:], g_vertices[:-1])
    g_G0, g_next = jax.lax.scan(step, g_vertices[-1], xs, reverse=True, unroll=unroll)
    # every step at once: g_next[j - 1] is the cotangent of vertices[j]
    G, G_next, x_prev, x = vertices[:-1], vertices[1:], X[:-1, None, :], X[1:, None, :]
    p = P[1:, None, :] if shared else P[1:]
    a_j = a[1:, None, None]
    _, V, denom = _step(G, x_prev, x, p, a_j)
    d = (jnp.sum((x - G) * p, axis=-1) / denom)[..., None]
    c = (jnp.sum(g_next * V, axis=-1) / denom)[..., None]
    g_V = d * (g_next - c * p)
    g_x = jnp.sum(c * p + g_V, axis=1)
    g_x_prev = -a[1:, None] * jnp.sum(g_V, axis=1)
    g_p = c * (x - G_next)
    g_p = jnp.sum(g_p, axis=1) if shared else g_p
    g_a = jnp.sum(g_V * (G - x_prev), axis=(1, 2))
    g_X = jnp.zeros_like(X).at[:-1].add(g_x_prev).at[1:].add(g_x)
    return (g_X, g_G0, jnp.concatenate([jnp.zeros_like(P[:1]), g_p]),
            jnp.concatenate([jnp.zeros_like(a[:1]), g_a]))


_vertices_adjoint.defvjp(_vertices_fwd, _vertices_bwd)


def construct_jax(directrix, generatrix, plane_normals, apex, unroll: int = 1, custom_adjoint: bool = True):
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
        Scan unrolling, a speed knob only (1 is fastest on CPU: the loop body stays small).
    custom_adjoint : bool
        Reverse mode (``jax.grad``, ``jax.vjp``) through the hand-written exact adjoint of the sweep,
        which stores only the vertices (Fig. 9 (1) at M = 10000: value and gradient of the sweep 13 ->
        5 ms); forward mode (``jax.jvp``) then is not defined. False: plain autodiff through the scan,
        both modes.

    Returns
    -------
    (M, N, 3) jax array
    """
    P = _normalize(plane_normals)
    if custom_adjoint:
        return _vertices_adjoint(directrix, generatrix, P, apex, int(unroll))
    return _vertices(directrix, generatrix, P, apex, int(unroll))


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
    vertices, cosine = _sweep(X, G0, P_full, a, unroll=1)  # unrolled loops run slower on CPU (10001, 8): 5.1 -> 3.7 ms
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
