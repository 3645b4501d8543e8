"""The fast front-triangle pass (Pillow fill by depth, exact test where the order is in doubt) against a plain
z-buffer: intersecting triangles, which painting alone gets wrong, come out right."""

from __future__ import annotations

import numpy as np

from ctubes.viz.zbuffer import depth_conflicts, front_triangles


def _reference(X, Y, Z, W, H):
    """Every pixel centre of every triangle, the nearest wins: the definition, one triangle at a time."""
    gx, gy = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    zbuf, owner = np.full((H, W), -np.inf), np.full((H, W), -1)
    for t in range(len(X)):
        (x0, x1, x2), (y0, y1, y2) = X[t], Y[t]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        w0 = ((x1 - gx) * (y2 - gy) - (x2 - gx) * (y1 - gy)) / area
        w1 = ((x2 - gx) * (y0 - gy) - (x0 - gx) * (y2 - gy)) / area
        w2 = 1 - w0 - w1
        z = w0 * Z[t, 0] + w1 * Z[t, 1] + w2 * Z[t, 2]
        win = (w0 >= 0) & (w1 >= 0) & (w2 >= 0) & (z > zbuf)
        zbuf[win], owner[win] = z[win], t
    return owner.ravel(), zbuf.ravel()


def test_two_triangles_through_each_other_are_split_along_their_intersection():
    # a flat one at depth 0 and one tilted from -1 (left) to +1 (right): its mean depth is the flat one's
    X = np.array([[2.0, 60, 30], [2, 60, 31]])
    Y = np.array([[2.0, 2, 60], [20, 20, 40]])
    Z = np.array([[0.0, 0, 0], [-1, 1, 0]])
    owner, depth_at = front_triangles(X, Y, Z, 64, 64)
    zbuf = depth_at(np.arange(64 * 64))
    assert list(depth_conflicts(X, Y, Z)) == [0, 1]
    left, right = 30 * 64 + 20, 30 * 64 + 40
    assert owner[left] == 0 and owner[right] == 1  # behind the flat one on the left, in front on the right
    assert zbuf[left] == 0.0 and zbuf[right] > 0


def test_a_random_soup_matches_a_plain_z_buffer_away_from_edges():
    rng = np.random.default_rng(7)
    centre = rng.uniform(20, 100, size=(30, 1, 2))
    corners = centre + rng.normal(scale=20.0, size=(30, 3, 2))
    X, Y = corners[..., 0], corners[..., 1]
    Z = rng.normal(size=(30, 1)) + rng.normal(scale=0.8, size=(30, 3))  # tilted: many cross each other
    assert len(depth_conflicts(X, Y, Z)) > 10
    owner, depth_at = front_triangles(X, Y, Z, 120, 120)
    zbuf = depth_at(np.arange(120 * 120))
    ref_owner, ref_z = _reference(X, Y, Z, 120, 120)
    # Pillow also fills the pixels an edge grazes: compare where the reference has one owner 2 pixels around
    grid = np.pad(ref_owner.reshape(120, 120), 2, constant_values=-2)
    around = np.stack([grid[2 + dy:122 + dy, 2 + dx:122 + dx] for dy in range(-2, 3) for dx in range(-2, 3)])
    inner = (np.all(around == around[0], axis=0).ravel()) & (ref_owner >= 0)
    assert inner.sum() > 1000
    assert np.array_equal(owner[inner], ref_owner[inner])
    assert np.allclose(zbuf[inner], ref_z[inner])
