"""Interpolating cubic splines as linear maps from control points to samples.

Section 4.2 samples the spline through the control points ``Q`` at ``M``
equispaced parameters. Interpolating splines are linear in their data, so the
sampling is a fixed ``(M, K)`` matrix ``S`` and ``X = S @ Q``: built once, it is
cheap and trivially differentiable.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.interpolate import CubicSpline

from ctubes.errors import InvalidInputError

__all__ = ["sample_spline", "sampling_matrix"]


@lru_cache(maxsize=64)
def _matrix(num_control_points: int, num_samples: int, closed: bool) -> np.ndarray:
    K, M = num_control_points, num_samples
    eye = np.eye(K)
    t = np.linspace(0.0, 1.0, M)
    if closed:
        # Periodic spline: Q_k sits at k / K and the curve returns to Q_0 at t = 1,
        # so the first and last samples coincide.
        knots = np.arange(K + 1) / K
        spline = CubicSpline(knots, np.vstack([eye, eye[:1]]), bc_type="periodic")
    else:
        knots = np.linspace(0.0, 1.0, K)
        spline = CubicSpline(knots, eye, bc_type="natural")
    S = spline(t)
    if closed:
        S[-1] = S[0]  # exact, not merely to rounding
    S.setflags(write=False)
    return S


def sampling_matrix(num_control_points: int, num_samples: int, closed: bool) -> np.ndarray:
    """Matrix mapping K control points to M equispaced spline samples.

    Parameters
    ----------
    num_control_points : int
        K, at least 3 for a closed (periodic) spline and 2 for an open (natural) one.
    num_samples : int
        M >= 2.
    closed : bool
        Periodic spline through ``Q_0 .. Q_{K-1}`` and back to ``Q_0``; else natural.

    Returns
    -------
    (M, K) float array, read-only. ``S @ Q`` gives the directrix.

    Examples
    --------
    >>> S = sampling_matrix(4, 9, closed=False)
    >>> S.shape
    (9, 4)
    >>> bool(np.allclose(S.sum(axis=1), 1.0))  # reproduces constants
    True
    >>> bool(np.allclose(S[[0, -1]] @ np.arange(4.0), [0.0, 3.0]))  # interpolates the ends
    True
    """
    K, M = int(num_control_points), int(num_samples)
    if K < (3 if closed else 2):
        raise InvalidInputError(f"control_points: a {'closed' if closed else 'open'} spline needs at least "
                                f"{3 if closed else 2} control points, received K={K}")
    if M < 2:
        raise InvalidInputError(f"M: at least 2 directrix samples are needed, received M={M}")
    return _matrix(K, M, bool(closed))


def sample_spline(control_points, num_samples: int, closed: bool) -> np.ndarray:
    """Sample the interpolating cubic spline through ``control_points``.

    Parameters
    ----------
    control_points : (K, 3) float array
    num_samples : int
        M.
    closed : bool

    Returns
    -------
    (M, 3) float array
    """
    Q = np.asarray(control_points, dtype=float)
    if Q.ndim != 2:
        raise InvalidInputError(f"control_points: expected shape (K, 3), received {Q.shape}")
    return sampling_matrix(Q.shape[0], num_samples, closed) @ Q
