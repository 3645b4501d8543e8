"""The explorer's per-update path: control points to gluing curves with one cached jitted kernel.

Dragging a point or moving a slider rebuilds the tube many times a second. The
cheap, shape-changing parts (spline sampling, bisector normals, generatrix
placement) run in numpy through the core formulas (``xp=numpy``); Algorithm 1 (:func:`ctubes.construct_jax`) and the
degeneracy checks run jitted on arrays padded to a few bucket sizes, so moving
the K, M or sides controls does not compile a new kernel for every value.
Padding is harmless: extra directrix samples continue the last edge straight
(an M-tube step, never degenerate) after the real ones, and extra generatrix
vertices repeat the first one; gluing curves are swept independently, so the
real rows are exactly those of the unpadded construction, and they are sliced
off before anything else sees them.

The same kernel builds the two other single-tube kinds, since Algorithm 1 only ever
moves vertices: a line-network generatrix (Fig. 20) is swept on all its graph vertices
and only its strips (the graph's edges) differ (:class:`ExplorerNetworkTube`); a double
cone-net (Appendix D) takes its first cross-section and planes from the apices
(:func:`ctubes.variants.conenets.conical_generatrix`, :func:`ctubes.variants.conenets.conical_plane_normals`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from ctubes import _jax  # noqa: F401
from ctubes.core.construction import DENOMINATOR_RTOL, construct_jax
from ctubes.core.generatrix import place_generatrix_jax
from ctubes.core.mtube import bisector_normals_jax, is_closed
from ctubes.core.spline import sampling_matrix
from ctubes.core.tube import Tube
from ctubes.errors import DegenerateConstructionError
from ctubes.explorer.design import Page, check_design
from ctubes.variants.line_network import NetworkTube

__all__ = ["bucket_M", "bucket_N", "build", "BuildResult", "ExplorerNetworkTube", "M_BUCKET", "N_BUCKETS", "warm_up"]

#: Directrix samples are padded to a multiple of this; generatrix vertices to the next of N_BUCKETS.
M_BUCKET = 256
N_BUCKETS = (4, 8, 16, 24, 32)


def bucket_M(M: int) -> int:
    """Padded number of directrix samples.

    >>> bucket_M(199), bucket_M(256), bucket_M(2000)
    (256, 256, 2048)
    """
    return -(-int(M) // M_BUCKET) * M_BUCKET


def bucket_N(N: int) -> int:
    """Padded number of generatrix vertices.

    >>> bucket_N(3), bucket_N(6), bucket_N(24)
    (4, 8, 24)
    """
    return next((b for b in N_BUCKETS if b >= N), int(N))


def _sweep_checked(X, G0, P, apex, valid):
    V = construct_jax(X, G0, P, apex)
    # The quantity construct() checks, eq. (3)'s denominator relative to |V| (eq. (2)), on real entries only.
    D = apex[1:, None, None] * (V[:-1] - X[:-1, None]) + X[1:, None] - V[:-1]
    cosine = jnp.abs(jnp.sum(D * P[1:], axis=-1)) / jnp.linalg.norm(D, axis=-1)
    cosine = jnp.where(valid, jnp.where(jnp.isnan(cosine), -1.0, cosine), jnp.inf)
    # The first bad step along the directrix, as construct() reports it (later ones follow from it).
    worst = jnp.argmax(cosine < DENOMINATOR_RTOL)
    finite = jnp.all(jnp.where(jnp.concatenate([valid[:1], valid], axis=0)[..., None], jnp.isfinite(V), True))
    return V, jnp.stack([jnp.min(cosine), worst.astype(float), finite.astype(float)])


@lru_cache(maxsize=1)
def _kernel():
    return jax.jit(_sweep_checked)


def warm_up(M: int, N: int, pause=None) -> None:
    """Compile the kernel for the buckets around ``(M, N)`` (the neighbouring M bucket and N buckets).

    Run on a background thread by the server so the first move of the K, M or sides controls into a
    new bucket does not stall; with the persistent compilation cache later sessions start warm.
    ``pause()``, if given, is called before each compilation (the server waits there while the page is
    being edited, so that compiling does not take the cores from an edit).
    """
    shapes = {(bucket_M(M), bucket_N(N)), (bucket_M(M) + M_BUCKET, bucket_N(N)),
              (max(M_BUCKET, bucket_M(M) - M_BUCKET), bucket_N(N))}
    shapes |= {(bucket_M(M), b) for b in N_BUCKETS[:2]}
    for Mb, Nb in sorted(shapes):
        if pause is not None:
            pause()
        X = np.c_[np.zeros(Mb), np.zeros(Mb), np.linspace(0.0, 1.0, Mb)]
        angles = 2 * np.pi * np.arange(Nb) / Nb
        G0 = np.c_[np.cos(angles), np.sin(angles), np.zeros(Nb)]
        P = np.broadcast_to([0.0, 0.0, 1.0], (Mb, Nb, 3))
        _kernel()(X, G0, P, np.ones(Mb), np.ones((Mb - 1, Nb), dtype=bool))


@dataclass(frozen=True)
class ExplorerNetworkTube(NetworkTube):
    """A :class:`ctubes.variants.line_network.NetworkTube` with the two flags the page's drawing code reads.

    Its strips are open surfaces (``closed_generatrix`` is False: they are drawn double-sided);
    fabrication, intersections and metrics see an ordinary NetworkTube (they test for ``edges``).
    """

    @property
    def closed_generatrix(self) -> bool:
        return False

    @property
    def closed_directrix(self) -> bool:
        return is_closed(self.directrix)


@dataclass(frozen=True)
class BuildResult:
    """A constructed tube and how long it took.

    Attributes
    ----------
    tube : ctubes.Tube or ExplorerNetworkTube
    build_s : float
        Wall time of the construction, seconds (compilation excluded after the first call of a bucket).
    """

    tube: Tube
    build_s: float


def _pad(X, P, G0, apex, Mb: int, Nb: int):
    M, N = P.shape[:2]
    e = X[-1] - X[-2]
    steps = np.arange(1, Mb - M + 1)[:, None]
    Xp = np.concatenate([X, X[-1] + steps * e], axis=0)
    unit = e / np.linalg.norm(e)
    Pp = np.empty((Mb, Nb, 3))
    Pp[:M, :N] = P
    Pp[:M, N:] = P[:, :1]
    Pp[M:] = unit
    Gp = np.concatenate([G0, np.repeat(G0[:1], Nb - N, axis=0)], axis=0)
    ap = np.concatenate([apex, np.ones(Mb - M)])
    valid = np.zeros((Mb - 1, Nb), dtype=bool)
    valid[:M - 1, :N] = True
    return Xp, Gp, Pp, ap, valid


def build(design) -> BuildResult:
    """Construct the tube of the page's Design through the cached jitted kernel.

    Parameters
    ----------
    design : ctubes.design.model.Design or ctubes.explorer.design.Page
        In the page's normal form (:func:`ctubes.explorer.design.page_design`).

    Returns
    -------
    BuildResult

    Raises
    ------
    InvalidInputError
        A value out of range (see :func:`ctubes.explorer.design.check_design`).
    DegenerateConstructionError
        Zero-length directrix edges, eq. (3)'s denominator near zero, or a non-finite vertex.

    Examples
    --------
    >>> from ctubes.explorer.design import example_design
    >>> r = build(example_design("trefoil", M=120))
    >>> r.tube.vertices.shape
    (120, 3, 3)
    >>> r.tube.metrics()["max_quad_nonplanarity"] < 1e-10
    True
    """
    design = design if isinstance(design, Page) else Page(design)
    check_design(design.design)
    t0 = time.perf_counter()
    M, N = design.M, design.N
    X = sampling_matrix(design.K, M, design.closed) @ design.control_points
    lengths = np.linalg.norm(np.diff(X, axis=0), axis=1)
    scale = float(np.linalg.norm(np.ptp(design.control_points, axis=0)))
    if not lengths.min() > 1e-12 * max(scale, 1e-300):
        j = int(np.argmin(lengths))
        raise DegenerateConstructionError("directrix edge has (nearly) zero length: two control points coincide "
                                          "or M is too large for the curve", j=j)
    if design.kind == "cone_net":
        from ctubes.variants.conenets import conical_generatrix, conical_plane_normals

        P_full = conical_plane_normals(X, design.cone_apices)
        P = P_full
        G0 = conical_generatrix(X, design.cone_apices, design.cone_net_lengths())
    elif design.plane_normals is not None:
        P = np.asarray(design.plane_normals, dtype=float)
        norms = np.linalg.norm(P, axis=-1, keepdims=True)
        if not norms.min() > 0:
            raise DegenerateConstructionError("a custom plane normal is the zero vector")
        P = P / norms
    else:
        P = bisector_normals_jax(X, design.closed, xp=np)
    if design.kind != "cone_net":
        P_full = np.broadcast_to(P[:, None, :] if P.ndim == 2 else P, (M, N, 3))
        G0 = place_generatrix_jax(X, design.profile(), np.radians(design.theta), 1.0, P_full[0], xp=np)
    apex = design.apex_values()
    padded = _pad(X, P_full, G0, apex, bucket_M(M), bucket_N(N))
    V, checks = _kernel()(*padded)
    V = np.asarray(V)[:M, :N]
    min_cos, worst, finite = np.asarray(checks)
    build_s = time.perf_counter() - t0
    if not min_cos >= DENOMINATOR_RTOL:
        jj, i = divmod(int(worst), padded[1].shape[0])
        raise DegenerateConstructionError(
            "eq. (3) denominator V . P is (nearly) zero: the cone apex lies on or near the directrix, or a "
            "plane normal deviates too far from the directrix tangent (Fig. 7)", j=jj + 1, i=i)
    if not finite:
        raise DegenerateConstructionError("construction produced a non-finite vertex")
    apex = np.asarray(apex, dtype=float)
    if design.kind == "line_network":
        tube = ExplorerNetworkTube(directrix=X, vertices=V, edges=np.array(design.edges), plane_normals=P, apex=apex,
                                   meta={"name": design.name})
    else:
        meta = {"name": design.name}
        if design.kind == "cone_net":
            meta["cone_apices"] = np.array(design.cone_apices)
        tube = Tube(directrix=X, vertices=V, plane_normals=P, apex=apex, closed_generatrix=design.closed_generatrix,
                    meta=meta)
    return BuildResult(tube=tube, build_s=build_s)
