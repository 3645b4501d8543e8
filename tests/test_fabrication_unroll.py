"""Unrolling is an isometry quad by quad; chaining follows the seam's cyclic shift."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import ctubes
from _random_tubes import admissible_normals, smooth_directrix
from ctubes.core.unroll import unroll_quads, unroll_strip, unrolled_quads
from ctubes.errors import DegenerateConstructionError
from ctubes.fabrication import FabricationOptions
from ctubes.fabrication.chain import Chain, chain_rulings, seam_chains, seam_cycles
from ctubes.fabrication.layout import unroll_chains
from ctubes.fabrication.overlap import self_overlaps

PAIRS = [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)]  # four edges, two diagonals


def distances(q):
    return np.stack([np.linalg.norm(q[:, a] - q[:, b], axis=-1) for a, b in PAIRS], axis=1)


def quads3d(near, far):
    return np.stack([near[:, 0], near[:, 1], far[:, 1], far[:, 0]], axis=1)


def random_tube(seed: int, closed: bool, nonplanar: bool):
    rng = np.random.default_rng(seed)
    M = int(rng.choice([24, 41]))  # few shapes: each new one costs a JAX compilation
    X = smooth_directrix(rng, M, closed=closed)
    n = int(rng.choice([3, 4, 6]))
    P = admissible_normals(rng, X, n if nonplanar else None, max_angle_deg=35.0)
    radius = 0.05 * float(np.linalg.norm(np.ptp(X, axis=0)))
    profile = ctubes.regular_polygon(n, radius) * rng.uniform(0.6, 1.4, size=(n, 1))
    try:
        tube = ctubes.build_tube(X, profile, plane_normals=P, apex=rng.uniform(0.8, 1.2, size=M))
    except DegenerateConstructionError:
        return None
    if tube.metrics()["max_quad_nonplanarity"] > 1e-10:
        return None
    return tube


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), closed=st.booleans(), nonplanar=st.booleans())
def test_unrolling_preserves_edges_and_diagonals(seed, closed, nonplanar):
    tube = random_tube(seed, closed, nonplanar)
    assume(tube is not None)
    flat_chains, _, _ = unroll_chains(tube, FabricationOptions(supports=True))
    for fc in flat_chains:
        d3 = distances(quads3d(fc.near, fc.far))
        d2 = distances(unrolled_quads(fc.flat_near, fc.flat_far))
        rel = np.abs(d2 - d3) / np.maximum(d3, 1e-300)
        assert rel.max() < 1e-9, (fc.name, rel.max())


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_unrolled_strip_is_connected(seed):
    tube = random_tube(seed, False, True)
    assume(tube is not None)
    S = tube.strips()
    fn, ff = unroll_quads(S[0, :-1], S[0, 1:])
    # Quad q + 1 starts exactly where quad q ended: one connected flat strip.
    assert np.abs(ff[:-1] - fn[1:]).max() < 1e-9 * np.ptp(ff)
    F = unroll_strip(S[0])
    assert F.shape == (tube.M, 2, 2)


def test_folded_square_unrolls_flat():
    near = np.array([[[0.0, 0, 0], [1, 0, 0]], [[0, 1, 0], [1, 1, 0]]])
    far = np.array([[[0.0, 1, 0], [1, 1, 0]], [[0, 1, 1], [1, 1, 1]]])
    fn, ff = unroll_quads(near, far, origin=1 + 2j, angle=np.pi / 2)
    assert np.allclose(fn[0], [[1, 2], [1, 3]])
    assert np.allclose(ff[1], [[-1, 2], [-1, 3]])


def test_zero_ruling_is_reported():
    near = np.array([[[0.0, 0, 0], [0, 0, 0]]])
    far = np.array([[[0.0, 1, 0], [1, 1, 0]]])
    with pytest.raises(DegenerateConstructionError, match="zero length"):
        unroll_quads(near, far)


@pytest.mark.parametrize("N,shift,expected", [
    (3, 1, [(0, 1, 2)]), (3, 2, [(0, 2, 1)]), (6, 2, [(0, 2, 4), (1, 3, 5)]), (4, 0, [(0,), (1,), (2,), (3,)]),
    (5, 5, [(0,), (1,), (2,), (3,), (4,)]),
])
def test_seam_cycles(N, shift, expected):
    chains = seam_cycles(N, shift)
    assert [c.strips for c in chains] == expected
    assert all(c.loop for c in chains)
    assert sorted(s for c in chains for s in c.strips) == list(range(N))


def synthetic_shifted_tube(N: int, shift: int, M: int = 40):
    """A twisted prism around a circle whose end cross-section is its start rotated by ``shift`` vertices.

    Rotating a regular N-gon by 2 pi k / N about the directrix while going round gives
    exactly the closure with cyclic shift k (the strips are not developable: only the
    chaining logic is tested on it).
    """
    t = np.linspace(0, 2 * np.pi, M)
    X = np.c_[3 * np.cos(t), 3 * np.sin(t), np.zeros(M)]
    normal = np.c_[np.cos(t), np.sin(t), np.zeros(M)]
    binormal = np.tile([0.0, 0.0, 1.0], (M, 1))
    twist = 2 * np.pi * shift / N * t / (2 * np.pi)
    phase = 2 * np.pi * np.arange(N) / N
    ang = phase[None, :] + twist[:, None]
    V = X[:, None] + 0.5 * (np.cos(ang)[..., None] * normal[:, None] + np.sin(ang)[..., None] * binormal[:, None])
    return ctubes.Tube(directrix=X, vertices=V, plane_normals=np.tile([0, 0, 1.0], (M, 1)), apex=np.ones(M))


@pytest.mark.parametrize("N,shift", [(3, 2), (3, 1), (4, 2), (5, 0)])
def test_seam_chaining_follows_the_shift(N, shift):
    tube = synthetic_shifted_tube(N, shift)
    chains, k, err = seam_chains(tube, True, 1e-6)
    assert k == shift and err < 1e-9
    g = np.gcd(shift, N) if shift else N
    assert len(chains) == g and all(len(c.strips) == N // g for c in chains)
    S = tube.strips()
    for c in chains:
        near, far, qs, qj = chain_rulings(S, c)
        # Across every seam inside the chain, the next strip starts where the previous one ended in 3D.
        seam = np.flatnonzero(np.diff(qs) != 0)
        if len(seam):
            assert np.abs(near[seam + 1] - far[seam]).max() < 1e-9
        if c.loop:
            assert np.abs(near[0] - far[-1]).max() < 1e-9


def test_chaining_off_or_open_ends_keeps_strips_apart():
    tube = synthetic_shifted_tube(3, 2)
    chains, k, _ = seam_chains(tube, False)
    assert k is None and [c.strips for c in chains] == [(0,), (1,), (2,)]
    rng = np.random.default_rng(3)
    X = smooth_directrix(rng, 30)
    open_tube = ctubes.build_tube(X, ctubes.regular_polygon(3, 0.2))
    chains, k, err = seam_chains(open_tube)
    assert k is None and err is None and not any(c.loop for c in chains)


def test_chain_rulings_order():
    S = np.arange(3 * 4 * 2 * 3, dtype=float).reshape(3, 4, 2, 3)
    near, far, qs, qj = chain_rulings(S, Chain((0, 2, 1), True))
    assert qs.tolist() == [0, 0, 0, 2, 2, 2, 1, 1, 1] and qj.tolist() == [0, 1, 2] * 3
    assert np.array_equal(near[3], S[2, 0]) and np.array_equal(far[2], S[0, 3])


def test_self_overlap_of_a_spiral_is_found_and_split():
    # A planar annulus strip going round 1.5 times overlaps itself once flat.
    t = np.linspace(0, 3 * np.pi, 121)
    A = np.c_[np.cos(t), np.sin(t), 0 * t]
    B = 1.3 * A
    strip = np.stack([A, B], axis=1)
    fn, ff = unroll_quads(strip[:-1], strip[1:])
    pairs = self_overlaps(unrolled_quads(fn, ff))
    assert len(pairs) and (pairs[:, 1] - pairs[:, 0]).min() > 60
    from ctubes.fabrication.overlap import first_partner
    from ctubes.fabrication.segments import split_chain

    R = np.concatenate([fn[:1], ff])
    ranges = split_chain(R, 100, 100, first_partner=first_partner(pairs, len(fn)))
    assert len(ranges) == 2
    for q0, q1 in ranges:
        inside = (pairs[:, 0] >= q0) & (pairs[:, 1] < q1)
        assert not inside.any()
