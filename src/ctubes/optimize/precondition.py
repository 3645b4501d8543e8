"""A smoothing preconditioner for the plane-normals block: L-BFGS-B on Sobolev-like variables.

The normal smoothness of eq. (10) is a sum of squared second differences along the directrix. Its Hessian
has eigenvalues from about 16 (the zig-zag mode) down to ``(2 pi / M)^4`` (the slow bends), so a stage whose
objective is dominated by it, once the closure of eq. (7) is met, is ill-conditioned like a 1-D biharmonic
problem: L-BFGS-B needs of the order of ``M`` iterations to smooth the long waves (Fig. 9 (3) ran to its cap of
1000, Fig. 10 planar to 1543). Running it on ``z`` with ``x = B z`` and ``B B^T = (H + mu I)^-1`` (``H`` the
second-difference Gram matrix of the free normals, ``mu`` a small multiple of its diagonal) takes the long
waves as far as the short ones per step: a preconditioned L-BFGS whose initial inverse Hessian is that of the
smoothness term plus a multiple of the identity.

Measured (benchmarks/table1.py, with the memory of 50 such stages get,
:class:`ctubes.optimize.solver.LbfgsSettings`): Fig. 12's three rows converge at the same objective in
0.34-0.39x the iterations, Fig. 11 in 0.6x; at their caps Fig. 9 (3) reaches J = 9.63e-4 against 1.08e-3
(its minimum is near 9.36e-4, 5978 plain iterations) and Fig. 9 (4) 1.19e-3 against 1.73e-3.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.linalg import solve_triangular

__all__ = ["BARRIER_WEIGHT", "MAX_SMOOTHING_SIZE", "SMOOTHING_SHIFT", "second_difference_gram", "smoothing_factor",
           "smoothing_transform"]

#: ``mu`` of :func:`smoothing_factor` relative to the largest diagonal entry of ``H``: the modes whose
#: smoothness curvature is below ``mu`` are scaled as one (the closure and unit-length terms rule them).
#: Measured on Table 1 (benchmarks/table1.py, 5 starts perturbed in the 12th digit for Fig. 10): 1e-3 and 1e-2
#: cut Fig. 12's iterations most but raise Fig. 10's objectives (median 1.3x at 1e-2, planar); 1e-1 cuts less;
#: 3e-2 kept Fig. 10's median objectives (1.00x planar, 1.02x non-planar) with fewer iterations (Fig. 10 has no
#: transform now, see BARRIER_WEIGHT).
SMOOTHING_SHIFT = 3e-2
#: Stages weighting the gluing-edge barrier of eq. (8) above this (the fold-over repairs of Fig. 10: 100 in the
#: gallery, 1e4 in Table 1) keep plain variables. Measured on Table 1's Fig. 10 planar, 8 starts perturbed in the
#: 12th digit: the preconditioner lowered the median objective (1.60e-2 -> 1.09e-2) and iterations (1977 ->
#: 1762), but the fold-over check R = 0 failed in 4 of 8 runs against 2 of 8 without it.
BARRIER_WEIGHT = 1.0
#: Largest factor ``B`` (rows) :func:`smoothing_transform` makes; a larger block keeps ``B = I`` (the dense
#: factor costs O(m^3) once and O(m^2 k) per evaluation: 0.07 ms at m = 198, k = 1, measured).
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
    shape = tuple(base_shape)
    F, width = expansion.src.shape[0], int(np.prod(shape[1:-1], dtype=int))  # width: N for (B, N, 3), else 1
    # E: free values -> full flat array; full row f, column i, component a reads base row src[f], i, component c
    mats = np.broadcast_to(np.eye(3), (F, 3, 3)) if expansion.mats is None else np.asarray(expansion.mats)
    f, i, a, c = np.meshgrid(np.arange(F), np.arange(width), np.arange(3), np.arange(3), indexing="ij")
    rows = ((f * width + i) * 3 + a).ravel()
    cols = ((expansion.src[f] * width + i) * 3 + c).ravel()
    E = sparse.csr_matrix((mats[f, a, c].ravel(), (rows, cols)), shape=(F * width * 3, int(np.prod(shape))))
    E = E[:, np.asarray(free)]
    # second differences over the rows, as eq. (10): cyclic over the M - 1 distinct rows when closed
    if closed:
        m = F - 1
        j = np.arange(m)
        L = sparse.csr_matrix((np.tile([1.0, 1.0, -2.0], m), (np.repeat(j, 3), np.c_[(j + 1) % m, (j - 1) % m, j]
                                                                                   .ravel())), shape=(m, F))
    else:
        j = np.arange(F - 2)
        L = sparse.csr_matrix((np.tile([1.0, 1.0, -2.0], F - 2), (np.repeat(j, 3), np.c_[j + 2, j, j + 1].ravel())),
                              shape=(F - 2, F))
    A = sparse.kron(L, sparse.identity(width * 3), format="csr") @ E
    return (A.T @ A).toarray()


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
    return np.sqrt(mu) * solve_triangular(L, np.eye(H.shape[0]), lower=True).T


def _row_structure(expansion, base_shape: tuple, free: np.ndarray) -> int | None:
    """``k`` when the normals' map acts on whole rows alike (no symmetry: no 3 x 3 matrices) and the free values
    are whole rows of ``k`` values each; then ``H = H_rows (x) I_k`` and ``B = B_rows (x) I_k``. Else None."""
    if expansion.mats is not None:
        return None
    k = int(np.prod(base_shape[1:], dtype=int))
    rows = np.asarray(free) // k
    if free.size % k or not np.array_equal(np.asarray(free), (rows[::k, None] * k + np.arange(k)).ravel()):
        return None
    return k


def smoothing_transform(problem, shift: float | None = None, max_size: int | None = None):
    """``(slice, B, k)`` for a tube problem's plane-normals block, or None when it has none to precondition.

    There is one when the normals are free, the stage's ``normal_smoothness`` has a positive weight, its
    ``gluing_edges`` at most :data:`BARRIER_WEIGHT` and the matrix ``B`` has at most ``max_size`` rows. The
    block's values are ``x = B (x) I_k z``: ``k`` is 1 (``B`` over every value) or, without a symmetry, the
    values per row (``B`` over the rows, each component alike, ``k^2`` times cheaper per evaluation: the
    knotted lamp has 145 rows of 3 values).

    Parameters
    ----------
    problem : ctubes.optimize.Problem
    shift, max_size : float, int
        See :data:`SMOOTHING_SHIFT` and :data:`MAX_SMOOTHING_SIZE`.

    Returns
    -------
    tuple of (slice, (n / k, n / k) float array, int) or None
    """
    shift = SMOOTHING_SHIFT if shift is None else shift
    max_size = MAX_SMOOTHING_SIZE if max_size is None else max_size
    weights = dict(zip(getattr(problem, "term_names", ()), getattr(problem, "weights", ()), strict=False))
    if not weights.get("normal_smoothness", 0.0) > 0 or weights.get("gluing_edges", 1.0) > BARRIER_WEIGHT:
        return None
    block = next((b for b in getattr(problem, "blocks", ()) if b.name == "plane_normals"), None)
    if block is None or not block.size or block.expansion is None:
        return None
    k = _row_structure(block.expansion, block.base0.shape, block.free) or 1
    if block.size // k > max_size:
        return None
    if k == 1:
        H = second_difference_gram(block.expansion, block.base0.shape, block.free, problem.closed)
    else:  # the rows' Gram matrix: one value per row (component 0 of a (B, 3) piece), the same row map
        H = second_difference_gram(block.expansion, (block.base0.shape[0], 3), block.free[::k] // k * 3,
                                   problem.closed)
    return slice(block.offset, block.offset + block.size), smoothing_factor(H, shift), k
