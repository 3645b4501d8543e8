"""Which face of a flat part is drawn: the tube's inside (default) or its outside.

Labels, ticks and score lines are engraved on the face the cutter sees. Unrolling keeps
each chain's orientation but not which face is up, so a chain whose drawn face would be
the wrong one is mirrored (``x -> -x``): lengths, angles and developability are untouched.
"Inside" is the side of each quad facing its directrix point (the cross-section's centre).
"""

from __future__ import annotations

import numpy as np

__all__ = ["drawn_normals", "orient_flat", "quad_centres", "shows_outside"]


def _quad_normals(near, far) -> np.ndarray:
    """Unit normals ``(Q, 3)`` of quads ``a = near[:, 0], b = near[:, 1], c = far[:, 1], d = far[:, 0]``."""
    n = np.cross(far[:, 1] - near[:, 0], far[:, 0] - near[:, 1])  # diagonals: robust for non-planar quads
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def drawn_normals(near, far, centre, inside: bool = True) -> np.ndarray:
    """Unit normals ``(Q, 3)`` of the quads pointing to the drawn face: to ``centre`` (``inside``) or away."""
    n = _quad_normals(near, far)
    mid = 0.25 * (near.sum(axis=1) + far.sum(axis=1))
    away = np.einsum("qk,qk->q", n, mid - np.asarray(centre)) > 0
    n = np.where(away[:, None] == inside, -n, n)
    return n


def shows_outside(near, far, flat_near, flat_far, centre) -> bool:
    """Whether the flat quads, seen from above (counter-clockwise up), show the tube's outside (area-weighted).

    Parameters
    ----------
    near, far : (Q, 2, 3) float arrays
        3D rulings of the quads (see :func:`ctubes.fabrication.chain.chain_rulings`).
    flat_near, flat_far : (Q, 2, 2) float arrays
        Their flat images.
    centre : (Q, 3) float array
        A point inside the tube for each quad (its directrix point).

    Examples
    --------
    A square in the plane z = 1 above the centre, laid flat as it is, shows its top (outside):

    >>> near = np.array([[[0.0, 0, 1], [1, 0, 1]]]); far = np.array([[[0.0, 1, 1], [1, 1, 1]]])
    >>> bool(shows_outside(near, far, near[..., :2], far[..., :2], np.zeros((1, 3))))
    True
    """
    n = _quad_normals(near, far)
    mid = 0.25 * (near.sum(axis=1) + far.sum(axis=1))
    out = np.sign(np.einsum("qk,qk->q", n, mid - np.asarray(centre)))
    # The flat quad's orientation in the same vertex order (a, b, c, d) as the 3D normal above.
    d1, d2 = flat_far[:, 1] - flat_near[:, 0], flat_far[:, 0] - flat_near[:, 1]
    up = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return bool(np.sum(out * up) > 0)


def orient_flat(near, far, flat_near, flat_far, centre, side: str = "inside"):
    """``flat_near, flat_far``, mirrored if needed so that the drawn face is the tube's ``side``."""
    if shows_outside(near, far, flat_near, flat_far, centre) == (side == "outside"):
        return flat_near, flat_far
    flip = np.array([-1.0, 1.0])
    return flat_near * flip, flat_far * flip


def quad_centres(directrix, quad_j) -> np.ndarray:
    """The directrix point in the middle of each quad ``j``: ``(Q, 3)``, a point inside the tube."""
    X = np.asarray(directrix, dtype=float)
    j = np.asarray(quad_j)
    return 0.5 * (X[j] + X[np.minimum(j + 1, len(X) - 1)])
