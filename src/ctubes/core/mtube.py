"""M-tubes (sections 2.3.2 and 3.4), rotation-minimizing transport and the defect angle.

A discrete M-tube is the C-tube with ``apex = 1`` and construction planes that
bisect consecutive directrix edges. Extruding a cross-section along one edge
and cutting it with the bisecting plane is a mitre joint, so the orthogonal
cross-sections of consecutive edges are mirror images across that plane: the
reflection across the bisecting planes is the discrete rotation-minimizing
transport, and the angle it accumulates around a closed directrix is the
defect angle ``phi`` of section 4.3.1.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ctubes import _jax  # noqa: F401
from ctubes._validate import as_float_array
from ctubes.errors import DegenerateConstructionError, InvalidInputError
from ctubes.tolerances import TINY

__all__ = ["bisector_normals", "bisector_normals_jax", "defect_angle", "is_closed", "reflect", "TAU", "transport"]

TAU = 2.0 * np.pi


def is_closed(directrix, rtol: float = 1e-9) -> bool:
    """Whether the polyline's last vertex repeats its first (relative to its bounding box)."""
    X = np.asarray(directrix, dtype=float)
    scale = float(np.ptp(X, axis=0).max()) if len(X) else 0.0
    return bool(len(X) > 2 and np.linalg.norm(X[-1] - X[0]) <= rtol * max(scale, TINY))


def bisector_normals_jax(directrix, closed: bool, xp=jnp):
    """Bisecting-plane normals of consecutive directrix edges, unchecked (pure JAX by default).

    Parameters
    ----------
    directrix : (M, 3) array
    closed : bool
        If True, ``directrix[-1] == directrix[0]`` and the seam's bisector uses the
        wrap-around edges.
    xp : module
        ``jax.numpy`` (traceable, differentiable) or ``numpy`` (no dispatch cost, for
        interactive use).

    Returns
    -------
    (M, 3) array of unit normals
    """
    E = directrix[1:] - directrix[:-1]
    T = E / xp.linalg.norm(E, axis=-1, keepdims=True)
    inner = T[:-1] + T[1:]
    if closed:
        seam = T[-1] + T[0]
        ends = (seam, seam)
    else:
        ends = (T[0], T[-1])
    P = xp.concatenate([ends[0][None], inner, ends[1][None]], axis=0)
    return P / xp.linalg.norm(P, axis=-1, keepdims=True)


def bisector_normals(directrix, closed: bool | None = None) -> np.ndarray:
    """Normals of the M-tube's construction planes: bisectors of consecutive edges.

    Parameters
    ----------
    directrix : (M, 3) float array
    closed : bool, optional
        Detected with :func:`is_closed` when omitted. At an open end the plane is
        orthogonal to the end edge.

    Returns
    -------
    (M, 3) float array of unit normals

    Examples
    --------
    >>> X = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]])
    >>> np.round(bisector_normals(X), 4).tolist()
    [[1.0, 0.0, 0.0], [0.7071, 0.7071, 0.0], [0.0, 1.0, 0.0]]
    """
    X = as_float_array("directrix", directrix, ("M", 3), min_sizes={0: 2})
    closed = is_closed(X) if closed is None else bool(closed)
    E = np.diff(X, axis=0)
    T = E / np.linalg.norm(E, axis=1, keepdims=True)
    pairs = np.linalg.norm(T[:-1] + T[1:], axis=1)
    bad = np.flatnonzero(pairs < 1e-8)
    if bad.size:
        raise DegenerateConstructionError("the directrix reverses direction here, so the bisecting plane "
                                          "is undefined", j=int(bad[0]) + 1)
    return bisector_normals_jax(X, closed, xp=np)


def reflect(vectors, normal):
    """Reflect ``vectors (..., 3)`` across the plane through the origin with unit ``normal (3,)``."""
    v = np.asarray(vectors, dtype=float)
    n = np.asarray(normal, dtype=float)
    return v - 2.0 * (v @ n)[..., None] * n


def transport(directrix, vector, closed: bool | None = None) -> np.ndarray:
    """Discrete rotation-minimizing transport of ``vector`` along the directrix edges.

    ``vector`` is made orthogonal to the first edge, then reflected across each
    bisecting plane in turn (section 2.3.2).

    Parameters
    ----------
    directrix : (M, 3) float array
    vector : (3,) float array
    closed : bool, optional
        For a closed directrix one more vector is appended: the transport across the
        seam, orthogonal to the first edge again.

    Returns
    -------
    (M - 1, 3) float array, or (M, 3) for a closed directrix: row ``j`` is
    orthogonal to edge ``j`` (the last row of a closed one to edge 0).
    """
    X = as_float_array("directrix", directrix, ("M", 3), min_sizes={0: 2})
    closed = is_closed(X) if closed is None else bool(closed)
    P = bisector_normals(X, closed)
    E = np.diff(X, axis=0)
    T0 = E[0] / np.linalg.norm(E[0])
    u = np.asarray(vector, dtype=float)
    u = u - (u @ T0) * T0
    if np.linalg.norm(u) < 1e-12:
        raise InvalidInputError("vector: must not be parallel to the first directrix edge")
    out = [u]
    for j in range(1, len(X) - 1):
        out.append(reflect(out[-1], P[j]))
    if closed:
        out.append(reflect(out[-1], P[0]))
    return np.array(out)


def defect_angle(directrix) -> float:
    """Defect angle ``phi`` of a closed directrix, in radians in ``[0, 2 pi)``.

    The angle by which a rotation-minimizing frame transported once around the
    curve comes back rotated against itself, counter-clockwise about the first
    edge (section 4.3.1). A regular n-gon generatrix whose vertices run
    counter-clockwise then ends with vertex ``i`` where vertex ``i + k`` started
    when ``phi = 2 pi k / n``. For a smooth curve ``phi`` is the total torsion mod
    2 pi (footnote 1) with torsion signed so that a right-handed helix has
    negative torsion; with the common sign ``tau = (X' x X'') . X''' / |X' x X''|^2``
    it is ``-integral(tau) mod 2 pi``. This sign reproduces the paper's trefoil,
    whose initial angle is nearest to 4 pi / 3 (Fig. 9).

    Parameters
    ----------
    directrix : (M, 3) float array, closed (last vertex repeats the first)

    Returns
    -------
    float

    Examples
    --------
    A planar curve has no torsion:

    >>> from ctubes.core.curves import sample_curve
    >>> X = sample_curve("circle", 50); X = np.vstack([X, X[:1]])
    >>> round(defect_angle(X), 9) % round(2 * np.pi, 9)
    0.0
    """
    X = as_float_array("directrix", directrix, ("M", 3), min_sizes={0: 4})
    if not is_closed(X):
        raise InvalidInputError("directrix: the defect angle needs a closed directrix whose last vertex "
                                f"repeats the first; the ends are {np.linalg.norm(X[-1] - X[0]):.3g} apart")
    E = np.diff(X, axis=0)
    T0 = E[0] / np.linalg.norm(E[0])
    seed = np.eye(3)[int(np.argmin(np.abs(T0)))]
    U = transport(X, seed, closed=True)
    u0, u1 = U[0], U[-1]
    angle = np.arctan2(np.cross(u0, u1) @ T0, u0 @ u1)
    return float(np.mod(angle, TAU))
