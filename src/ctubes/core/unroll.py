"""Isometric unrolling of developable quad strips into the plane, quad by quad.

Each quad of a C-tube strip is planar, so mapping it rigidly into the plane keeps
its four edges and both diagonals. Consecutive quads share a ruling: the next
quad is laid out in the frame of that shared ruling, which makes the flat strip
one connected piece. Frames are composed with complex numbers (a rotation is a
unit complex factor), so the whole strip unrolls without a Python loop.
"""

from __future__ import annotations

import numpy as np

from ctubes._validate import as_float_array
from ctubes.errors import DegenerateConstructionError
from ctubes.tolerances import DEGENERATE_RTOL, TINY

__all__ = ["quad_local_steps", "RULING_RTOL", "unroll_quads", "unroll_strip", "unrolled_quads"]

#: Ruling length, relative to the strip's size, below which a quad's frame is undefined.
RULING_RTOL = DEGENERATE_RTOL


def quad_local_steps(near, far):
    """Where each quad's far ruling lies in the frame of its near ruling.

    The frame of ruling ``(a, b)`` has its origin at ``a``, x axis towards ``b`` and
    y axis ``n x e1`` in the quad's plane, ``n`` the quad normal
    ``(c - a) x (d - b)`` of quad ``a, b, c, d`` (far ruling ``(d, c)``).

    Parameters
    ----------
    near, far : (Q, 2, 3) float arrays
        Rulings ``(a, b)`` and ``(d, c)`` of every quad.

    Returns
    -------
    step : (Q,) complex array
        Far ``a`` (that is ``d``) in the near frame.
    turn : (Q,) float array
        Angle of the far ruling's direction in the near frame, radians.
    """
    a, b = near[:, 0], near[:, 1]
    d, c = far[:, 0], far[:, 1]
    e1 = b - a
    length = np.linalg.norm(e1, axis=1)
    size = max(float(np.ptp(np.concatenate([near, far]).reshape(-1, 3), axis=0).max()), TINY)
    bad = np.flatnonzero(length <= RULING_RTOL * size)
    if bad.size:
        raise DegenerateConstructionError(f"ruling of quad {int(bad[0])} has zero length: the strip cannot be "
                                          "unrolled there", j=int(bad[0]))
    e1 = e1 / length[:, None]
    n = np.cross(c - a, d - b)
    # A quad whose diagonals are parallel is a degenerate sliver: any in-plane normal will do.
    fallback = np.cross(e1, d - a)
    weak = np.linalg.norm(n, axis=1) <= 1e-14 * size**2
    n = np.where(weak[:, None], fallback, n)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), TINY)
    e2 = np.cross(n, e1)
    p = d - a
    q = c - d
    step = np.einsum("qk,qk->q", p, e1) + 1j * np.einsum("qk,qk->q", p, e2)
    turn = np.arctan2(np.einsum("qk,qk->q", q, e2), np.einsum("qk,qk->q", q, e1))
    return step, turn


def unroll_quads(near, far, origin: complex = 0j, angle: float = 0.0):
    """Unroll a sequence of quads, each laid out on the placed far ruling of the previous one.

    Quad ``q + 1`` starts from where quad ``q``'s far ruling landed, so a seam where
    ``near[q + 1]`` only approximately equals ``far[q]`` (the ends of a closed tube)
    still gives one connected strip, and each quad stays congruent to its own 3D quad.

    Parameters
    ----------
    near, far : (Q, 2, 3) float arrays
        Rulings of quad ``q``: ``near[q] = (a, b)``, ``far[q] = (d, c)`` for the quad ``a, b, c, d``.
    origin : complex
        Flat position of ``near[0, 0]``.
    angle : float
        Direction of ``near[0, 0] -> near[0, 1]`` in the plane, radians.

    Returns
    -------
    flat_near, flat_far : (Q, 2, 2) float arrays
        The quads' rulings in the plane. Every quad is congruent to its 3D quad
        (up to the quad's non-planarity).

    Examples
    --------
    A unit square folded at a right angle unrolls into a 2 x 1 rectangle:

    >>> near = np.array([[[0.0, 0, 0], [1, 0, 0]], [[0, 1, 0], [1, 1, 0]]])
    >>> far = np.array([[[0.0, 1, 0], [1, 1, 0]], [[0, 1, 1], [1, 1, 1]]])
    >>> fn, ff = unroll_quads(near, far)
    >>> np.round(ff[-1], 12).tolist()
    [[0.0, 2.0], [1.0, 2.0]]
    """
    near = as_float_array("near", near, ("Q", 2, 3), min_sizes={0: 1})
    far = as_float_array("far", far, (near.shape[0], 2, 3))
    step, turn = quad_local_steps(near, far)
    near_len = np.linalg.norm(near[:, 1] - near[:, 0], axis=1)
    far_len = np.linalg.norm(far[:, 1] - far[:, 0], axis=1)
    # Frame of quad q is w_q (direction) at z_q (position); quad q hands frame
    # w_q e^{i turn_q} at z_q + w_q step_q to quad q + 1.
    phi = angle + np.concatenate([[0.0], np.cumsum(turn[:-1])])
    w = np.exp(1j * phi)
    z = origin + np.concatenate([[0j], np.cumsum(w[:-1] * step[:-1])])
    za = z
    zb = z + w * near_len
    wf = w * np.exp(1j * turn)
    zd = z + w * step
    zc = zd + wf * far_len
    to2 = lambda v: np.stack([v.real, v.imag], axis=-1)  # noqa: E731
    flat_near = np.stack([to2(za), to2(zb)], axis=1)
    flat_far = np.stack([to2(zd), to2(zc)], axis=1)
    return flat_near, flat_far


def unroll_strip(strip, origin: complex = 0j, angle: float = 0.0) -> np.ndarray:
    """Unroll one strip given by its rulings.

    Parameters
    ----------
    strip : (R, 2, 3) float array
        Rulings, ``strip[r] = (A_r, B_r)``; quad ``r`` is ``A_r, B_r, B_{r+1}, A_{r+1}``.
    origin : complex
    angle : float

    Returns
    -------
    (R, 2, 2) float array
        Flat rulings.

    Examples
    --------
    >>> import ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 99, closed=True)
    >>> tube = ctubes.build_tube(X, ctubes.regular_polygon(3, 0.3))
    >>> S = tube.strips()
    >>> F = unroll_strip(S[0])
    >>> bool(np.allclose(np.linalg.norm(F[:, 1] - F[:, 0], axis=1), np.linalg.norm(S[0, :, 1] - S[0, :, 0], axis=1)))
    True
    """
    R = as_float_array("strip", strip, ("R", 2, 3), min_sizes={0: 2})
    fn, ff = unroll_quads(R[:-1], R[1:], origin=origin, angle=angle)
    return np.concatenate([fn[:1], ff], axis=0)


def unrolled_quads(flat_near, flat_far) -> np.ndarray:
    """(Q, 4, 2) flat quads ``a, b, c, d`` in the vertex order of :func:`ctubes.core.metrics.strip_faces`."""
    return np.stack([flat_near[:, 0], flat_near[:, 1], flat_far[:, 1], flat_far[:, 0]], axis=1)
