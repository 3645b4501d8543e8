"""The gallery's own curves and surfaces (Figs. 14, 16, 17, 19), in plain numpy.

They are registered in :data:`ctubes.core.curves.CURVES` beside the knots of
:mod:`ctubes.core.parametric`, so a design file and the API name them the same way. Unlike those,
they are not differentiable by ``jax`` (the Klein bottle's powers are numpy's, which the gallery
goldens were computed with): sample them, do not pass them to the smooth construction.

>>> Q = zigzag_trefoil(np.arange(12) / 12)
>>> Q.shape
(12, 3)
"""

from __future__ import annotations

import numpy as np

from ctubes.core.parametric import TAU, trefoil

__all__ = ["bridge", "enneper_boundary", "enneper_surface", "klein_bottle", "klein_bottle_sections",
           "zigzag_trefoil"]


def zigzag_trefoil(t, amplitude: float = 0.35, teeth: int = 12):
    """Trefoil whose samples at ``t = k / teeth`` alternate inward and outward (Fig. 19).

    Sampled at ``teeth`` points it is a zig-zag polyline that keeps the trefoil's
    3-fold symmetry when ``teeth`` is a multiple of 6.
    """
    p = np.asarray(trefoil(np.asarray(t, dtype=float)))
    radial = p * np.array([1.0, 1.0, 0.0])
    radial /= np.linalg.norm(radial, axis=-1, keepdims=True)
    sign = np.cos(np.pi * teeth * np.asarray(t, dtype=float))  # +1, -1, ... at the samples
    return p + amplitude * sign[..., None] * radial


def _enneper(r, s):
    """Enneper's surface at polar coordinates ``(r, s)`` of its parameter disc."""
    x = r * np.cos(s) - r**3 / 3 * np.cos(3 * s)
    y = -r * np.sin(s) - r**3 / 3 * np.sin(3 * s)
    z = r**2 * np.cos(2 * s)
    return np.stack([x, y, z], -1)


def enneper_boundary(t, radius: float = 1.2):
    """Boundary of Enneper's minimal surface over the disc of ``radius`` (Fig. 17), see :func:`enneper_surface`."""
    return _enneper(radius, TAU * np.asarray(t, dtype=float))


def enneper_surface(radius: float = 1.2, rings: int = 60, sectors: int = 240) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of Enneper's surface over the polar disc ``r <= radius``.

    Returns
    -------
    vertices : (V, 3) float array
    faces : (F, 3) int array
    """
    r = np.linspace(0.0, radius, rings + 1)[1:]
    s = TAU * np.arange(sectors) / sectors
    R, S = np.meshgrid(r, s, indexing="ij")
    verts = np.concatenate([np.zeros((1, 3)), _enneper(R, S).reshape(-1, 3)])
    faces = []
    for k in range(sectors):
        faces.append((0, 1 + k, 1 + (k + 1) % sectors))
    for i in range(rings - 1):
        for k in range(sectors):
            a = 1 + i * sectors + k
            b = 1 + i * sectors + (k + 1) % sectors
            faces.append((a, a + sectors, b))
            faces.append((b, a + sectors, b + sectors))
    return verts, np.asarray(faces, dtype=np.int64)


def _klein_bottle_surface(u, v):
    """The 'bottle' immersion of the Klein bottle, ``u`` in [0, pi] along the tube, ``v`` around it."""
    cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
    x = -2 / 15 * cu * (3 * cv - 30 * su + 90 * cu**4 * su - 60 * cu**6 * su + 5 * cu * cv * su)
    y = -1 / 15 * su * (3 * cv - 3 * cu**2 * cv - 48 * cu**4 * cv + 48 * cu**6 * cv - 60 * su
                        + 5 * cu * cv * su - 5 * cu**3 * cv * su - 80 * cu**5 * cv * su + 80 * cu**7 * cv * su)
    z = 2 / 15 * (3 + 5 * cu * su) * sv
    return np.stack([x, y, z], -1)


def klein_bottle_sections(t, trim: float = 0.04, samples: int = 64):
    """Centre and mean radius of the Klein bottle's cross-section circles at ``t`` in [0, 1] (Fig. 14).

    ``t`` maps to ``u = pi (trim + (1 - 2 trim) t)``: the tube stops ``trim`` short of the bottle's
    bottom, where its centre line has a cusp (the tube turns inside out there, which a sweep cannot do).
    """
    u = np.pi * (trim + (1 - 2 * trim) * np.asarray(t, dtype=float))[..., None]
    v = TAU * np.arange(samples) / samples
    pts = _klein_bottle_surface(u, v)
    centre = pts.mean(axis=-2)
    radius = np.linalg.norm(pts - centre[..., None, :], axis=-1).mean(axis=-1)
    return centre, radius


def klein_bottle(t, trim: float = 0.04):
    """Centre line of the Klein bottle's tube, open: its two ends meet at the bottle's bottom (Fig. 14)."""
    return klein_bottle_sections(t, trim)[0]


def bridge(t, span: float = 0.8, loop: float = 1.2, offset: float = 0.25):
    """An open arch with a loop-the-loop in the middle (Fig. 16): a prolate cycloid arc.

    With ``tau = 2 pi (t - 1/2)``: ``x = span tau - loop sin tau``, ``z = loop (1 + cos tau)``,
    ``y = offset sin tau``. For ``loop > span`` the curve runs backwards over the top and crosses
    itself, passing ``2 offset sin(tau_c)`` apart at the crossing, so a thick tube collides with itself there.
    """
    tau = TAU * (np.asarray(t, dtype=float) - 0.5)
    x = span * tau - loop * np.sin(tau)
    z = loop * (1 + np.cos(tau))
    y = offset * np.sin(tau)
    return np.stack([x, y, z], -1)
