"""The directrix spline of eq. (4) in exact B-spline (non-rational NURBS) form, for CAD files.

:func:`ctubes.core.spline.sampling_matrix` samples the interpolating cubic through the
control points ``Q_0 .. Q_{K-1}`` placed at uniform parameters ``u_k``. That interpolant is
a C2 piecewise cubic whose breakpoints are the ``u_k``, so it is exactly a degree-3 B-spline
with one knot at every breakpoint:

- open (natural end conditions, ``u_k = k / (K - 1)``): the clamped knot vector
  ``[0, 0, 0, 0, u_1, ..., u_{K-2}, 1, 1, 1, 1]`` and ``K + 2`` B-spline control points;
- closed (periodic, ``u_k = k / K`` and back to ``Q_0`` at 1): the uniform knots
  ``k / K`` for ``k = -3 .. K + 3`` and ``K + 3`` control points whose last three repeat
  the first three, which is what Rhino calls a periodic curve.

Interpolation is linear in the data, so the B-spline control points are ``C @ Q`` for a
fixed ``(n, K)`` matrix ``C``, built once per ``(K, closed)`` like the sampling matrix.
Evaluating the B-spline at ``t_j = j / (M - 1)`` gives ``sampling_matrix(K, M, closed) @ Q``
to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from ctubes._validate import as_float_array

__all__ = ["DEGREE", "DirectrixNurbs", "directrix_nurbs"]

#: The directrix spline is cubic.
DEGREE = 3


@lru_cache(maxsize=64)
def _form(num_control_points: int, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    K = num_control_points
    eye = np.eye(K)
    if closed:
        # the same periodic interpolant as the sampling matrix: Q_k at k / K, Q_0 again at 1
        spline = make_interp_spline(np.arange(K + 1) / K, np.vstack([eye, eye[:1]]), k=DEGREE, bc_type="periodic")
    else:
        spline = make_interp_spline(np.linspace(0.0, 1.0, K), eye, k=DEGREE, bc_type="natural")
    knots, C = np.array(spline.t, dtype=float), np.array(spline.c, dtype=float)
    # exact rather than to rounding: the periodic wrap, and clamped ends that interpolate Q_0 and Q_{K-1}
    if closed:
        C[-DEGREE:] = C[:DEGREE]
    else:
        C[[0, -1]] = eye[[0, -1]]
    knots.setflags(write=False)
    C.setflags(write=False)
    return knots, C


@dataclass(frozen=True)
class DirectrixNurbs:
    """A cubic B-spline curve on the parameter interval [0, 1].

    Attributes
    ----------
    knots : (n + 4,) float array
        Full knot vector (``degree + 1`` end knots each side, the convention of
        :class:`scipy.interpolate.BSpline`).
    points : (n, 3) float array
        Control points (weights all 1: the curve is polynomial, not rational).
    closed : bool
        Periodic: the last ``degree`` points repeat the first ones.
    degree : int
    """

    knots: np.ndarray
    points: np.ndarray
    closed: bool
    degree: int = DEGREE

    @property
    def rhino_knots(self) -> np.ndarray:
        """(n + 2,) float array: the knot vector without its two superfluous end knots, as Rhino and
        openNURBS store it."""
        return self.knots[1:-1]

    def __call__(self, t) -> np.ndarray:
        """Points at parameters ``t`` in [0, 1]: ``(..., 3)`` float array."""
        return BSpline(self.knots, self.points, self.degree, extrapolate=False)(np.asarray(t, dtype=float))


def directrix_nurbs(control_points, closed: bool, scale: float = 1.0) -> DirectrixNurbs:
    """The exact B-spline form of the directrix spline through ``control_points`` (eq. (4)).

    Parameters
    ----------
    control_points : (K, 3) float array
        The spline's interpolated points ``Q``, as in :class:`ctubes.optimize.params.TubeParams`.
    closed : bool
        Periodic spline (a closed directrix) or natural spline.
    scale : float
        Factor applied to the result (e.g. millimetres per model unit); B-splines are
        affine invariant, so scaling the control points scales the curve exactly.

    Returns
    -------
    DirectrixNurbs

    Examples
    --------
    >>> from ctubes.core.spline import sample_spline
    >>> Q = np.array([[0.0, 0, 0], [1, 2, 0], [3, 1, 1], [4, 0, 2]])
    >>> curve = directrix_nurbs(Q, closed=False)
    >>> curve.points.shape, curve.rhino_knots.shape
    ((6, 3), (8,))
    >>> t = np.linspace(0.0, 1.0, 31)
    >>> bool(np.abs(curve(t) - sample_spline(Q, 31, closed=False)).max() < 1e-12)
    True
    >>> ring = directrix_nurbs(Q, closed=True)
    >>> ring.points.shape, bool(np.array_equal(ring.points[:3], ring.points[-3:]))
    ((7, 3), True)
    """
    closed = bool(closed)
    Q = as_float_array("control_points", control_points, ("K", 3), min_sizes={0: 3 if closed else 2})
    knots, C = _form(Q.shape[0], closed)
    return DirectrixNurbs(knots=knots, points=float(scale) * (C @ Q), closed=closed)
