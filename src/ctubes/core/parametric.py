"""Closed-form space curves: the knots, helix and conics of :data:`ctubes.core.curves.CURVES`.

Every curve maps ``t`` in ``[0, 1]`` to points ``(..., 3)``. Given a JAX array (or a tracer) it computes
with ``jax.numpy``, so that its derivatives (for the smooth construction) come from ``jax.jacfwd``;
given numbers or numpy arrays, with numpy: sampling a curve for a design costs no JAX compile. Closed
curves satisfy ``curve(0) == curve(1)``.

>>> [round(float(v), 6) + 0.0 for v in trefoil(0.0)]
[3.0, 0.0, 0.0]
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ctubes import _jax  # noqa: F401  (float64)

__all__ = ["TAU", "circle", "ellipse", "figure_eight", "helix", "torus_knot", "trefoil"]

TAU = 2.0 * np.pi


def _parameter(t):
    """``(xp, t)``: the array module for ``t`` (``jax.numpy`` for a JAX array or tracer, else numpy) and ``t``."""
    if isinstance(t, jax.Array):
        return jnp, t
    return np, np.asarray(t, dtype=float)


def trefoil(t):
    """Trefoil knot of section 4.3.1: (cos s + 2 cos 2s, sin s - 2 sin 2s, -sin 3s), s = 2 pi t."""
    xp, t = _parameter(t)
    s = TAU * t
    return xp.stack([xp.cos(s) + 2 * xp.cos(2 * s), xp.sin(s) - 2 * xp.sin(2 * s), -xp.sin(3 * s)], -1)


def figure_eight(t):
    """Figure-eight knot ((2 + cos 2s) cos 3s, (2 + cos 2s) sin 3s, sin 4s), s = 2 pi t."""
    xp, t = _parameter(t)
    s = TAU * t
    r = 2 + xp.cos(2 * s)
    return xp.stack([r * xp.cos(3 * s), r * xp.sin(3 * s), xp.sin(4 * s)], -1)


def torus_knot(t, p: int = 2, q: int = 3, major_radius: float = 1.0, minor_radius: float = 0.3):
    """(p, q) torus knot: p turns about the z axis, q turns about the torus core."""
    xp, t = _parameter(t)
    s = TAU * t
    r = major_radius + minor_radius * xp.cos(q * s)
    return xp.stack([r * xp.cos(p * s), r * xp.sin(p * s), minor_radius * xp.sin(q * s)], -1)


def helix(t, radius: float = 1.0, pitch: float = 0.5, turns: float = 2.0):
    """Helix about z; ``pitch`` is the rise per turn."""
    xp, t = _parameter(t)
    s = TAU * turns * t
    return xp.stack([radius * xp.cos(s), radius * xp.sin(s), pitch * s / TAU], -1)


def circle(t, radius: float = 1.0):
    """Circle of given radius in the xy plane."""
    xp, t = _parameter(t)
    s = TAU * t
    return xp.stack([radius * xp.cos(s), radius * xp.sin(s), 0.0 * s], -1)


def ellipse(t, a: float = 1.5, b: float = 1.0):
    """Ellipse with semi-axes a (x) and b (y) in the xy plane."""
    xp, t = _parameter(t)
    s = TAU * t
    return xp.stack([a * xp.cos(s), b * xp.sin(s), 0.0 * s], -1)
