"""Closed-form space curves in ``jax.numpy``: the knots, helix and conics of :data:`ctubes.core.curves.CURVES`.

Every curve maps ``t`` in ``[0, 1]`` to points ``(..., 3)``; written with ``jax.numpy`` so that
its derivatives (for the smooth construction) come from ``jax.jacfwd``. Closed curves satisfy
``curve(0) == curve(1)``.

>>> [round(float(v), 6) + 0.0 for v in trefoil(0.0)]
[3.0, 0.0, 0.0]
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ctubes import _jax  # noqa: F401  (float64)

__all__ = ["TAU", "circle", "ellipse", "figure_eight", "helix", "torus_knot", "trefoil"]

TAU = 2.0 * np.pi


def trefoil(t):
    """Trefoil knot of section 4.3.1: (cos s + 2 cos 2s, sin s - 2 sin 2s, -sin 3s), s = 2 pi t."""
    s = TAU * jnp.asarray(t)
    return jnp.stack([jnp.cos(s) + 2 * jnp.cos(2 * s), jnp.sin(s) - 2 * jnp.sin(2 * s), -jnp.sin(3 * s)], -1)


def figure_eight(t):
    """Figure-eight knot ((2 + cos 2s) cos 3s, (2 + cos 2s) sin 3s, sin 4s), s = 2 pi t."""
    s = TAU * jnp.asarray(t)
    r = 2 + jnp.cos(2 * s)
    return jnp.stack([r * jnp.cos(3 * s), r * jnp.sin(3 * s), jnp.sin(4 * s)], -1)


def torus_knot(t, p: int = 2, q: int = 3, major_radius: float = 1.0, minor_radius: float = 0.3):
    """(p, q) torus knot: p turns about the z axis, q turns about the torus core."""
    s = TAU * jnp.asarray(t)
    r = major_radius + minor_radius * jnp.cos(q * s)
    return jnp.stack([r * jnp.cos(p * s), r * jnp.sin(p * s), minor_radius * jnp.sin(q * s)], -1)


def helix(t, radius: float = 1.0, pitch: float = 0.5, turns: float = 2.0):
    """Helix about z; ``pitch`` is the rise per turn."""
    s = TAU * turns * jnp.asarray(t)
    return jnp.stack([radius * jnp.cos(s), radius * jnp.sin(s), pitch * s / TAU], -1)


def circle(t, radius: float = 1.0):
    """Circle of given radius in the xy plane."""
    s = TAU * jnp.asarray(t)
    return jnp.stack([radius * jnp.cos(s), radius * jnp.sin(s), 0.0 * s], -1)


def ellipse(t, a: float = 1.5, b: float = 1.0):
    """Ellipse with semi-axes a (x) and b (y) in the xy plane."""
    s = TAU * jnp.asarray(t)
    return jnp.stack([a * jnp.cos(s), b * jnp.sin(s), 0.0 * s], -1)
