"""Packing invariants: parts inside the usable area, never closer than the gap."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ctubes.errors import CTubeError
from ctubes.fabrication.drawing import transform
from ctubes.fabrication.geometry import points_in_polygon, segments_cross
from ctubes.fabrication.nest import default_cell, grow_cells, nest, raster_nest
from ctubes.fabrication.pack import pack_rectangles
from ctubes.fabrication.segments import fit_angle, split_chain
from ctubes.fabrication.sparrow import available


def arc_strip(rng):
    """A random curved flat strip outline, like an unrolled C-tube strip."""
    n = int(rng.integers(5, 30))
    turn = rng.uniform(-0.25, 0.25)
    ang = np.cumsum(np.full(n, turn)) + rng.uniform(0, 2 * np.pi)
    step = rng.uniform(2, 8)
    mid = np.cumsum(step * np.c_[np.cos(ang), np.sin(ang)], axis=0)
    normal = np.c_[-np.sin(ang), np.cos(ang)] * rng.uniform(3, 15)
    return np.concatenate([mid + normal, (mid - normal)[::-1]])


def min_distance(A, B):
    d = np.inf
    for P, Q in ((A, B), (B, A)):
        a, b = Q, np.roll(Q, -1, axis=0)
        ab = b - a
        t = np.clip(np.einsum("pik,ik->pi", P[:, None] - a[None], ab) / np.maximum(np.sum(ab * ab, axis=1), 1e-300),
                    0, 1)
        proj = a[None] + t[..., None] * ab[None]
        d = min(d, float(np.linalg.norm(P[:, None] - proj, axis=-1).min()))
    return d


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), grain=st.booleans())
def test_nest_keeps_parts_apart_and_inside(seed, grain):
    rng = np.random.default_rng(seed)
    parts = [arc_strip(rng) for _ in range(int(rng.integers(3, 12)))]
    W, H, gap = 150.0, 100.0, 2.0
    chords = [float(np.arctan2(*(p[len(p) // 2 - 1] - p[0])[::-1])) for p in parts]
    # The raster grows each part by a few cells: the pipeline fits segments with that pad, so does this test.
    pad = (grow_cells(gap, default_cell(W, H)) + 1) * default_cell(W, H)
    fits = [fit_angle(p, W - 2 * pad, H - 2 * pad, "grain" if grain else "free", c)
            for p, c in zip(parts, chords, strict=True)]
    keep = [k for k, f in enumerate(fits) if f is not None]
    parts = [parts[k] for k in keep]
    chords = [chords[k] for k in keep]
    places = nest(parts, W, H, gap, "grain" if grain else "free", chord_angles=chords,
                  fit_angles=[fits[k] for k in keep])
    placed = [transform(p, pl.angle, pl.offset) for p, pl in zip(parts, places, strict=True)]
    for P in placed:
        assert P.min() >= -1e-9 and P[:, 0].max() <= W + 1e-9 and P[:, 1].max() <= H + 1e-9
    for a in range(len(placed)):
        for b in range(a + 1, len(placed)):
            if places[a].sheet != places[b].sheet:
                continue
            A, B = placed[a], placed[b]
            assert not segments_cross(A, np.roll(A, -1, axis=0), B, np.roll(B, -1, axis=0)).any()
            assert not points_in_polygon(A, B).any() and not points_in_polygon(B, A).any()
            assert min_distance(A, B) >= gap - 1e-9
    if grain:
        for pl, c in zip(places, chords, strict=True):
            a = (pl.angle + c) % np.pi
            assert min(a, np.pi - a) < 1e-9


def test_shelf_packing_fills_sheets_in_order():
    places = pack_rectangles([[10, 5]] * 7, 25, 12, gap=1)
    assert [p.sheet for p in places] == [0, 0, 0, 0, 1, 1, 1]


def test_split_respects_max_length_and_fits():
    x = np.linspace(0, 300, 301)
    y = 20 * np.sin(x / 40)
    R = np.stack([np.c_[x, y], np.c_[x, y + 6]], axis=1)
    ranges = split_chain(R, 120, 60, max_length=90)
    mids = R.mean(axis=1)
    for q0, q1 in ranges:
        L = np.linalg.norm(np.diff(mids[q0:q1 + 1], axis=0), axis=1).sum()
        assert L <= 90 + 1e-9
        assert fit_angle(R[q0:q1 + 1].reshape(-1, 2), 120, 60) is not None
    assert ranges[0][0] == 0 and ranges[-1][1] == 300


def test_split_never_ends_in_a_sliver_where_near_equal_segments_fit():
    """A strip straight, then curling: equal lengths do not fit (the curled part needs shorter segments), and the
    greedy cuts from one end left a last segment of 2 quads, too small to hold a label. The cuts are moved towards
    equal lengths within what fits: the same number of segments, none under 30 quads."""
    kappa = np.zeros(157)
    kappa[50:141] = 0.1192
    theta = np.concatenate([[0.0], np.cumsum(kappa)])
    tangent = np.c_[np.cos(theta), np.sin(theta)]
    mid = np.concatenate([[[0.0, 0.0]], np.cumsum(tangent[:-1], axis=0)])
    normal = np.c_[-tangent[:, 1], tangent[:, 0]]
    R = np.stack([mid - 2.5 * normal, mid + 2.5 * normal], axis=1)
    greedy = split_chain(R, 30, 20, balance=False)
    assert len(greedy) == 5 and greedy[-1][1] - greedy[-1][0] <= 2
    ranges = split_chain(R, 30, 20)
    assert len(ranges) == 5 and ranges[0][0] == 0 and ranges[-1][1] == 157
    assert all(a[1] == b[0] for a, b in zip(ranges[:-1], ranges[1:], strict=True))
    assert min(q1 - q0 for q0, q1 in ranges) >= 30
    for q0, q1 in ranges:
        assert fit_angle(R[q0:q1 + 1].reshape(-1, 2), 30, 20) is not None


def _sheet_check(parts, places, W, H, gap):
    placed = [transform(p, pl.angle, pl.offset) for p, pl in zip(parts, places, strict=True)]
    for P in placed:
        assert P.min() >= 0 and P[:, 0].max() <= W and P[:, 1].max() <= H
    for a in range(len(placed)):
        for b in range(a + 1, len(placed)):
            if places[a].sheet == places[b].sheet:
                assert min_distance(placed[a], placed[b]) >= gap - 1e-9


@pytest.mark.skipif(not available(), reason="spyrrow is not installed")
@pytest.mark.sparrow
def test_sparrow_saves_sheets_keeps_gaps_and_repeats_for_a_seed(monkeypatch):
    from ctubes.fabrication import nestcache

    monkeypatch.setattr(nestcache, "folder", lambda: None)  # the second nesting is computed, not read back
    # Eight half rings: bottom-left masks waste their insides, sparrow nests them into each other.
    t = np.linspace(0, np.pi, 24)
    ring = np.concatenate([np.c_[40 * np.cos(t), 40 * np.sin(t)], np.c_[30 * np.cos(t), 30 * np.sin(t)][::-1]])
    parts = [ring.copy() for _ in range(8)]
    W, H, gap = 200.0, 120.0, 2.0
    raster = raster_nest(parts, W, H, gap)
    # A limit far above what the evaluation budget takes: the budget, not the clock, ends the solve (repeatable).
    first = nest(parts, W, H, gap, engine="sparrow", time_limit=60, seed=3)
    again = nest(parts, W, H, gap, engine="sparrow", time_limit=60, seed=3)
    assert max(p.sheet for p in first) < max(p.sheet for p in raster)
    assert first == again
    _sheet_check(parts, first, W, H, gap)


@pytest.mark.skipif(not available(), reason="spyrrow is not installed")
@pytest.mark.sparrow
def test_sparrow_grain_keeps_the_chord_along_x():
    rng = np.random.default_rng(5)
    parts = [arc_strip(rng) for _ in range(8)]
    chords = [float(np.arctan2(*(p[len(p) // 2 - 1] - p[0])[::-1])) for p in parts]
    W, H, gap = 400.0, 300.0, 3.0
    places = nest(parts, W, H, gap, rotation="grain", chord_angles=chords, engine="sparrow", time_limit=3)
    _sheet_check(parts, places, W, H, gap)
    for pl, c in zip(places, chords, strict=True):
        a = (pl.angle + c) % np.pi
        assert min(a, np.pi - a) < 1e-12


@pytest.mark.sparrow
def test_without_spyrrow_every_engine_is_the_raster_packer(monkeypatch):
    from ctubes.fabrication import nest as nest_module

    monkeypatch.setattr(nest_module, "available", lambda: False)
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
    for engine in ("auto", "sparrow"):
        assert nest_module.nest([sq] * 3, 25, 12, 1, engine=engine) == raster_nest([sq] * 3, 25, 12, 1)
    with pytest.raises(CTubeError, match="engine"):
        nest_module.nest([sq], 25, 12, 1, engine="magic")


@pytest.mark.sparrow
def test_sparrow_shapes_contain_the_outline_and_bad_ones_fall_back():
    """A long, thin, nearly collinear outline (a chair strip, Fig. 15) reaches the solver as a simple polygon
    containing it; an outline the solver still refuses gives None (the raster packer takes over), not a crash."""
    import shapely

    from ctubes.fabrication import sparrow

    t = np.linspace(0.0, 1.0, 400)
    top = np.c_[1000 * t, 5 + 1e-7 * np.sin(40 * t)]
    outline = np.r_[top, top[::-1] - [0, 5]]
    shape = sparrow._shape(outline)
    g = shapely.Polygon(shape)
    assert g.is_valid and g.contains(shapely.Polygon(outline).buffer(-1e-9))
    if sparrow.available():
        bow = np.array([[0, 0], [10, 10], [10, 0], [0, 10]], dtype=float)  # self-crossing even as given

        class Refusing:
            def solve(self, config):
                raise ValueError("Invalid StripPackingInstance")

        real = sparrow.spyrrow.StripPackingInstance
        try:
            sparrow.spyrrow.StripPackingInstance = lambda *a, **k: Refusing()
            assert sparrow.sparrow_nest([bow], 100.0, 100.0, 1.0, [None], time_limit=1.0) is None
        finally:
            sparrow.spyrrow.StripPackingInstance = real
