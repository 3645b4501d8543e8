"""The explorer's per-update path: control points to gluing curves in one jitted call.

Dragging a point or moving a slider rebuilds the tube many times a second, so
the whole chain (spline sampling, bisector normals, generatrix placement,
Algorithm 1 and the degeneracy checks) is one jitted function per shape
``(K, M, N, normal layout)``; the checks are reduced to a few scalars on the
device and the numpy side only reads them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from .. import _jax  # noqa: F401
from ..construction import DENOMINATOR_RTOL, construct_jax
from ..errors import DegenerateConstructionError
from ..generatrix import place_generatrix_jax
from ..mtube import bisector_normals_jax
from ..spline import sampling_matrix
from ..tube import Tube
from .design import ExplorerDesign, check_design


def _normalize(v):
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def _build(S, Q, profile, theta, apex, custom_normals, closed: bool, use_custom: bool):
    X = S @ Q
    P = _normalize(custom_normals) if use_custom else bisector_normals_jax(X, closed)
    first = P[0]
    G0 = place_generatrix_jax(X, profile, theta, 1.0, first)
    V = construct_jax(X, G0, P, apex)
    # The same quantities construct() checks, on the device: eq. (3)'s relative denominator.
    Pf = jnp.broadcast_to(P[:, None, :] if P.ndim == 2 else P, V.shape)
    D = apex[1:, None, None] * (V[:-1] - X[:-1, None]) + X[1:, None] - V[:-1]  # eq. (2)
    cosine = jnp.abs(jnp.sum(D * Pf[1:], axis=-1)) / jnp.linalg.norm(D, axis=-1)
    edges = jnp.linalg.norm(X[1:] - X[:-1], axis=-1)
    worst = jnp.argmin(jnp.where(jnp.isnan(cosine), -1.0, cosine))
    checks = jnp.stack([jnp.nanmin(jnp.where(jnp.isnan(cosine), -1.0, cosine)), worst.astype(float),
                        jnp.min(edges), jnp.all(jnp.isfinite(V)).astype(float)])
    return X, P, V, checks


@lru_cache(maxsize=16)
def _compiled(closed: bool, use_custom: bool):
    return jax.jit(lambda S, Q, pr, th, a, P: _build(S, Q, pr, th, a, P, closed, use_custom))


@dataclass(frozen=True)
class BuildResult:
    """A constructed tube and how long it took.

    Attributes
    ----------
    tube : ctubes.Tube
    build_s : float
        Wall time of the jitted construction, seconds (compilation excluded after the first call).
    """

    tube: Tube
    build_s: float


def build(design: ExplorerDesign) -> BuildResult:
    """Construct the tube of ``design`` through the cached jitted pipeline.

    Parameters
    ----------
    design : ExplorerDesign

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
    check_design(design)
    t0 = time.perf_counter()
    S = sampling_matrix(design.K, design.M, design.closed)
    use_custom = design.normal_mode == "custom"
    P_in = design.plane_normals if use_custom else np.zeros((design.M, 3))
    apex = design.apex_values()
    f = _compiled(bool(design.closed), use_custom)
    X, P, V, checks = f(S, design.control_points, design.profile(), np.radians(design.theta), apex, P_in)
    X, P, V, checks = np.asarray(X), np.asarray(P), np.asarray(V), np.asarray(checks)
    build_s = time.perf_counter() - t0
    min_cos, worst, min_edge, finite = checks
    scale = float(np.linalg.norm(np.ptp(design.control_points, axis=0)))
    if not min_edge > 1e-12 * max(scale, 1e-300):
        raise DegenerateConstructionError("a directrix edge has (nearly) zero length: two control points "
                                          "coincide or M is too large for the curve")
    if not min_cos >= DENOMINATOR_RTOL:
        jj, i = divmod(int(worst), V.shape[1])
        raise DegenerateConstructionError(
            "eq. (3) denominator V . P is (nearly) zero: the cone apex lies on or near the directrix, or a "
            "plane normal deviates too far from the directrix tangent (Fig. 7)", j=jj + 1, i=i)
    if not finite:
        raise DegenerateConstructionError("construction produced a non-finite vertex")
    tube = Tube(directrix=X, vertices=V, plane_normals=P, apex=np.asarray(apex, dtype=float),
                closed_generatrix=design.closed_generatrix, meta={"name": design.name})
    return BuildResult(tube=tube, build_s=build_s)
