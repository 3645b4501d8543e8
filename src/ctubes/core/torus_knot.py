"""Fig. 12's torus-knot directrix, and the minor radius at which its rotation-minimizing tube closes.

The rotation-minimizing (Maekawa-Scholz) M-tube of a closed directrix closes only when its
defect angle is a multiple of 2 pi / N; along the family of (1, 7) torus knots of minor
radius r the defect angle changes continuously, so a bisection finds such an r.

>>> r, steps = closing_minor_radius(tol=1e-4)
>>> round(r, 3), steps
(0.205, 7)
"""

from __future__ import annotations

import numpy as np

from ctubes.core.curves import sample_curve
from ctubes.core.mtube import defect_angle
from ctubes.core.spline import sampling_matrix
from ctubes.errors import InvalidInputError

__all__ = ["closing_minor_radius", "torus_knot_directrix"]


def torus_knot_directrix(minor_radius: float, K: int = 84, M: int = 470, p: int = 1, q: int = 7,
                         major_radius: float = 1.0) -> np.ndarray:
    """(M, 3) float array: the periodic spline through K samples of the (p, q) torus knot (Table 1: K = 84, M = 470)."""
    Q = sample_curve("torus_knot", K, p=p, q=q, major_radius=major_radius, minor_radius=float(minor_radius))
    return sampling_matrix(K, M, True) @ np.asarray(Q, dtype=float)


def closing_minor_radius(lo: float = 0.2, hi: float = 0.21, tol: float = 1e-7, **knot) -> tuple[float, int]:
    """Bisection (as Maekawa and Scholz do) for the minor radius whose rotation-minimizing M-tube closes.

    The defect angle, wrapped to ``(-pi, pi]``, changes sign once in ``[lo, hi]``.

    Parameters
    ----------
    lo, hi : float
        Bracket of minor radii.
    tol : float
        Width of the final bracket.
    **knot
        Other arguments of :func:`torus_knot_directrix` (K, M, p, q, major_radius).

    Returns
    -------
    (minor_radius, bisection steps)

    Raises
    ------
    InvalidInputError
        The defect angle has the same sign at both ends of the bracket.
    """
    def f(r):
        phi = defect_angle(torus_knot_directrix(r, **knot))
        return (phi + np.pi) % (2 * np.pi) - np.pi

    flo, fhi = f(lo), f(hi)
    if np.sign(flo) == np.sign(fhi):
        raise InvalidInputError(f"closing_minor_radius: the defect angle does not change sign on [{lo}, {hi}]")
    steps = 0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if np.sign(fm) == np.sign(flo):
            lo, flo = mid, fm
        else:
            hi = mid
        steps += 1
    return 0.5 * (lo + hi), steps
