"""A smoothing preconditioner for the plane-normals block: L-BFGS-B on Sobolev-like variables.

The normal smoothness of eq. (10) is a sum of squared second differences along the directrix. Its Hessian
has eigenvalues from about 16 (the zig-zag mode) down to ``(2 pi / M)^4`` (the slow bends), so a stage whose
objective is dominated by it, once the closure of eq. (7) is met, is ill-conditioned like a 1-D biharmonic
problem: L-BFGS-B needs of the order of ``M`` iterations to smooth the long waves (Fig. 9 (3) ran to its cap of
1000, Fig. 10 planar to 1543). Running it on ``z`` with ``x = B z`` and ``B B^T = (H + mu I)^-1`` (``H`` the
second-difference Gram matrix of the free normals, ``mu`` a small multiple of its diagonal) takes the long
waves as far as the short ones per step: a preconditioned L-BFGS whose initial inverse Hessian is that of the
smoothness term plus a multiple of the identity.

Measured (benchmarks/table1.py): Fig. 12's three rows converge at the same objective in 0.45-0.73x the
iterations, Fig. 14 in 0.8x; Fig. 9 (3) is not conditioned by the smoothness alone (the closure's stiff
directions set its pace: it converges to J = 9.4e-4 in 2801 iterations against 5978, but both are at
1.08e-3 after 1000).
"""

from __future__ import annotations

import numpy as np

__all__ = ["MAX_SMOOTHING_SIZE", "SMOOTHING_SHIFT", "second_difference_gram", "smoothing_factor",
           "smoothing_transform"]

#: ``mu`` of :func:`smoothing_factor` relative to the largest diagonal entry of ``H``: the modes whose
#: smoothness curvature is below ``mu`` are scaled as one (the closure and unit-length terms rule them).
#: Measured on Table 1 (benchmarks/table1.py, 5 starts perturbed in the 12th digit for Fig. 10): 1e-3 and 1e-2
#: cut Fig. 12's iterations most but raise Fig. 10's objectives (median 1.3x at 1e-2, planar); 1e-1 cuts less;
#: 3e-2 keeps Fig. 10's median objectives (1.00x planar, 1.02x non-planar) with fewer iterations.
SMOOTHING_SHIFT = 3e-2
#: Largest plane-normals block (free values) that gets the dense factor; larger ones keep ``B = I``
#: (the factor costs O(n^3) once and O(n^2) per evaluation).
MAX_SMOOTHING_SIZE = 1200


def second_difference_gram(expansion, base_shape: tuple, free: np.ndarray, closed: bool) -> np.ndarray:
    """``A^T A`` with ``A`` the map from the free normal values to the second differences of eq. (10).

    Parameters
    ----------
    expansion : ctubes.optimize.symmetry.Expansion
        The normals' map from the fundamental piece to the full ``(M, 3)`` (or ``(M, N, 3)``) array
        (linear: normals have no offsets).
    base_shape : tuple
        Shape of the fundamental piece, ``(B, 3)`` or ``(B, N, 3)``.
    free : (n,) int array
        Flat indices of the free entries of the piece.
    closed : bool
        Cyclic second differences over the ``M - 1`` distinct vertices, as the term.

    Returns
    -------
    (n, n) float array
        Symmetric positive semidefinite.

    Examples
    --------
    >>> from ctubes.optimize.symmetry import identity_expansion
    >>> H = second_difference_gram(identity_expansion(4), (4, 3), np.arange(12), closed=False)
    >>> H.shape, bool(np.allclose(H, H.T)), float(H[0, 0]), float(H[3, 3])
    ((12, 12), True, 1.0, 5.0)
    """
    n = int(free.size)
    basis = np.zeros((n, int(np.prod(base_shape))))
    basis[np.arange(n), free] = 1.0
    basis = basis.reshape((n,) + tuple(base_shape))
    full = basis[:, expansion.src]
    if expansion.mats is not None:
        full = np.einsum("fab,kf...b->kf...a", expansion.mats, full)
    if closed:
        Z = full[:, :-1]
        D = np.roll(Z, -1, axis=1) + np.roll(Z, 1, axis=1) - 2.0 * Z
    else:
        D = full[:, 2:] + full[:, :-2] - 2.0 * full[:, 1:-1]
    A = D.reshape(n, -1)
    return A @ A.T


def smoothing_factor(H: np.ndarray, shift: float = SMOOTHING_SHIFT) -> np.ndarray:
    """``B`` with ``B B^T = mu (H + mu I)^-1``, ``mu = shift * max diag(H)``: its singular values are at most 1,
    1 for the modes ``H`` does not see (the smoothest keep their step), and about ``shift^1/2`` for the roughest.

    ``B = mu^1/2 L^-T`` for the Cholesky factor ``L`` of ``H + mu I``; it is upper triangular. A zero ``H``
    gives the identity.

    Examples
    --------
    >>> H = np.diag([4.0, 1.0, 0.0])
    >>> B = smoothing_factor(H, shift=0.25)
    >>> np.round(np.diag(B @ B.T), 3).tolist()
    [0.2, 0.5, 1.0]
    """
    H = np.asarray(H, dtype=float)
    mu = shift * float(np.max(np.diag(H), initial=0.0))
    if not mu > 0:
        return np.eye(H.shape[0])
    C = H + mu * np.eye(H.shape[0])
    L = np.linalg.cholesky(C)
    return np.sqrt(mu) * np.linalg.inv(L).T


def smoothing_transform(problem, shift: float | None = None, max_size: int | None = None):
    """``(slice, B)`` for a tube problem's plane-normals block, or None when it has none to precondition.

    There is one when the normals are free, the stage's ``normal_smoothness`` has a positive weight and the
    block has at most ``max_size`` free values.

    Parameters
    ----------
    problem : ctubes.optimize.Problem
    shift, max_size : float, int
        See :data:`SMOOTHING_SHIFT` and :data:`MAX_SMOOTHING_SIZE`.

    Returns
    -------
    tuple of (slice, (n, n) float array) or None
    """
    shift = SMOOTHING_SHIFT if shift is None else shift
    max_size = MAX_SMOOTHING_SIZE if max_size is None else max_size
    weights = dict(zip(getattr(problem, "term_names", ()), getattr(problem, "weights", ()), strict=False))
    if not weights.get("normal_smoothness", 0.0) > 0:
        return None
    block = next((b for b in getattr(problem, "blocks", ()) if b.name == "plane_normals"), None)
    if block is None or not 0 < block.size <= max_size or block.expansion is None:
        return None
    H = second_difference_gram(block.expansion, block.base0.shape, block.free, problem.closed)
    return slice(block.offset, block.offset + block.size), smoothing_factor(H, shift)
