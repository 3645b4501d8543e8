"""Named tolerances shared by the geometry, the optimizer and the fabrication code.

Every threshold that decides "is this zero?", "is this degenerate?" or "is this planar?" is named here once,
so that a reader sees what a comparison means and a change is made in one place. Relative tolerances are
multiplied by a length scale of the input (its bounding-box size, an edge length, ...) at the call site.

>>> TINY < 1e-200 < DEGENERATE_RTOL < PLANARITY_TOL < OFF_PLANE_RTOL
True
"""

from __future__ import annotations

__all__ = ["DEGENERATE_RTOL", "OFF_PLANE_RTOL", "PLANARITY_TOL", "TINY"]

TINY = 1e-300
"""Floor of a denominator or a norm: ``x / max(n, TINY)`` cannot divide by zero, and only changes the result
where ``n`` is (numerically) zero, so a zero vector stays zero instead of becoming NaN."""

DEGENERATE_RTOL = 1e-12
"""A length at most this times the input's size counts as zero: a repeated point, a zero-length edge."""

PLANARITY_TOL = 1e-10
"""Largest quad non-planarity (:func:`ctubes.core.metrics.quad_nonplanarity`) of a tube that is developable by
construction: the construction of Algorithm 1 is exact up to rounding, far below this."""

OFF_PLANE_RTOL = 1e-9
"""Relative distance (over the input's size) beyond which a point counts as off the plane it should lie in."""
