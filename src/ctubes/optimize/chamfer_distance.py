"""The symmetric squared chamfer distance of section 4.3.2 (eq. (5)'s target fit), in two forms.

:func:`chamfer` takes the minima inside the compiled function over the distance matrix, O(|A| |B|);
:func:`closest_points` finds them on the host with k-d trees, O(M log M), and :func:`chamfer_at` differentiates
the distances to them. The gradient of a minimum is the gradient at its argmin, so both forms have the same
value and gradient (ties aside, where the chamfer distance is not differentiable anyway).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

__all__ = ["DENSE_CHAMFER_MAX", "chamfer", "chamfer_at", "closest_points"]

#: Above this many vertex-target pairs the target fit's minima come from k-d trees on the host (one host
#: round trip per evaluation); below, the distance matrix inside the compiled function is cheaper
#: (Fig. 9 (1), M = 199: 0.75 against 1.05 ms CPU per value-and-gradient).
DENSE_CHAMFER_MAX = 1 << 17


def chamfer(A, B):
    """Symmetric squared chamfer distance of section 4.3.2, ``d(A, B) = d_C(A, B) + d_C(B, A)``.

    Same value as :func:`ctubes.core.metrics.chamfer_squared`; for large sets the distance matrix comes
    from one matrix product instead of an ``(M, M, 3)`` difference tensor, which halves the gradient's
    cost (Fig. 9 (1): 0.95 to 0.55 ms per value-and-gradient, CPU time, one thread).
    """
    if A.shape[0] * B.shape[0] <= 4096:
        # small sets (cross-sections): the difference form keeps full precision near closure
        D2 = jnp.sum((A[:, None, :] - B[None, :, :]) ** 2, axis=-1)
    else:
        c = jnp.mean(B, axis=0)  # centred, so the expanded form cancels less
        A, B = A - c, B - c
        D2 = jnp.sum(A**2, axis=1)[:, None] + jnp.sum(B**2, axis=1)[None, :] - 2.0 * A @ B.T
    return jnp.mean(jnp.min(D2, axis=1)) + jnp.mean(jnp.min(D2, axis=0))


def closest_points(A: np.ndarray, B: np.ndarray, tree_B: cKDTree) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the closest point of ``B`` to every point of ``A`` ``(|A|,)`` and of ``A`` to every point of
    ``B`` ``(|B|,)``; ``tree_B`` is ``B``'s k-d tree (built once), ``A``'s is built here.

    >>> A = np.array([[0.0, 0, 0], [1, 0, 0]]); B = np.array([[0.9, 0, 0], [0.2, 0, 0], [0.3, 0, 0]])
    >>> [i.tolist() for i in closest_points(A, B, cKDTree(B))]
    [[1, 0], [1, 0, 0]]
    """
    _, to_b = tree_B.query(A)
    _, to_a = cKDTree(A).query(B)
    return np.asarray(to_b, dtype=np.int32), np.asarray(to_a, dtype=np.int32)


def chamfer_at(A, B, to_b, to_a):
    """:func:`chamfer` with the minima at given closest points (from :func:`closest_points`)."""
    return jnp.mean(jnp.sum((A - B[to_b]) ** 2, axis=-1)) + jnp.mean(jnp.sum((A[to_a] - B) ** 2, axis=-1))
