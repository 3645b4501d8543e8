"""Fabrication of line-network tubes (Fig. 20): one part per graph edge, every strip on a curve named."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ctubes
from ctubes.fabrication import FabricationOptions, fabricate, plan
from ctubes.fabrication.tabs import role_carriers
from ctubes.fabrication.topology import curve_degrees, other_strips, side_curves, tab_first
from ctubes.io.mesh import read_obj_groups
from ctubes.variants.line_network import build_network_tube, hollow_beam_profile


@pytest.fixture(scope="module")
def beam():
    X = ctubes.sample_spline(ctubes.sample_curve("helix", 8), 30, closed=False)
    profile, edges = hollow_beam_profile(4, 0.3, 0.18)
    return build_network_tube(X, profile, edges)


def options(**kw):
    base = dict(tube_radius=12.0, sheet_width=600.0, sheet_height=400.0, formats=("svg", "obj", "supports"))
    base.update(kw)
    return FabricationOptions(**base)


def test_polygon_tube_topology_is_the_ring():
    X = ctubes.sample_spline(ctubes.sample_curve("circle", 8), 21, closed=True)
    tube = ctubes.build_tube(X, ctubes.regular_polygon(5, 0.2))
    sc = side_curves(tube)
    others = other_strips(sc, tube.N)
    s = np.arange(5)
    assert np.array_equal(others[:, 0, 0], (s - 1) % 5) and np.array_equal(others[:, 1, 0], (s + 1) % 5)
    # the first part of each curve is the side-B one, as the polygon tabs always were
    assert np.array_equal(tab_first(sc, tube.N), np.tile([False, True], (5, 1)))


@settings(max_examples=40, deadline=None)
@given(st.sets(st.tuples(st.integers(0, 6), st.integers(0, 6)).filter(lambda e: e[0] != e[1]), min_size=1,
               max_size=12))
def test_every_two_strip_curve_has_exactly_one_first_part(edge_set):
    seen, edges = set(), []
    for u, v in edge_set:
        if (v, u) not in seen:
            seen.add((u, v))
            edges.append((u, v))
    sc = np.array(edges)
    first = tab_first(sc, 7)
    deg = curve_degrees(sc, 7)
    j = np.arange(10)
    for g in range(7):
        on = np.argwhere(sc == g)
        assert first[sc == g].sum() == (1 if deg[g] == 2 else 0)
        if deg[g] == 2:
            # alternate tabs of the two parts are complementary: each quad glued by exactly one tab
            (s0, d0), (s1, d1) = on
            c0 = role_carriers(j, np.ones(10, bool), np.full(10, first[s0, d0]), 2, "alternate")
            c1 = role_carriers(j, np.ones(10, bool), np.full(10, first[s1, d1]), 2, "alternate")
            assert np.all(c0 ^ c1)
        others = other_strips(sc, 7)
        for s, d in on:
            got = set(others[s, d][others[s, d] >= 0].tolist())
            assert got == {int(t) for t, _ in on} - {int(s)}


def test_plan_names_every_strip_on_a_shared_curve(beam):
    p = plan(beam, options(joining="tabs", formats=()))
    segs, res = p["segments"], p["result"]
    assert res.strips == 12 and res.chains == 12 and res.shift is None
    lookup = {(int(s), int(j)): k for k, seg in enumerate(segs) if seg.kind == "strip"
              for s, j in zip(seg.quad_strip, seg.quad_j, strict=True)}
    sc = side_curves(beam)
    for seg in (s for s in segs if s.kind == "strip"):
        n = seg.num_quads
        for side in (0, 1):
            ids = seg.neighbour_sets[side]
            assert ids.shape == (n, 2)  # every curve of the radial beam carries three strips
            for q in range(n):
                s, j = int(seg.quad_strip[q]), int(seg.quad_j[q])
                g = sc[s, side]
                want = {lookup[(t, j)] for t in np.flatnonzero((sc == g).any(axis=1)) if t != s}
                assert set(ids[q].tolist()) == want
        # no tab where three strips meet: the outline is the bare strip (and its end tab), holes instead
        assert len(seg.outline) == 2 * (n + 1) + (2 if seg.next >= 0 else 0)
        assert seg.holes


def test_shared_curve_holes_match_on_all_parts(beam):
    p = plan(beam, options(joining="holes", formats=()))
    by_curve: dict = {}
    for seg in p["segments"]:
        for _t, g, m in seg.hole_keys:
            by_curve.setdefault(g, []).append(m)
    deg = beam.degrees()
    assert sorted(by_curve) == list(range(beam.N))
    for g, ms in by_curve.items():
        counts = np.bincount(ms)
        counts = counts[counts > 0]
        # every hole of a curve is punched in each of the three strips sharing it (a few dropped near segment ends)
        assert counts.max() == deg[g] == 3
        assert (counts == 3).sum() >= 0.8 * len(counts)


def test_tabs_where_two_strips_meet():
    # a square with one diagonal: curves 0 and 2 carry three strips, curves 1 and 3 two
    X = ctubes.sample_spline(ctubes.sample_curve("helix", 8), 30, closed=False)
    profile = ctubes.regular_polygon(4, 0.25)
    net = build_network_tube(X, profile, [[0, 1], [1, 2], [2, 3], [3, 0], [0, 2]])
    p = plan(net, options(joining="tabs", tab_side="one_sided", end_joint="none", formats=()))
    sc = side_curves(net)
    deg = curve_degrees(sc, 4)
    tabbed_curves = set()
    for seg in p["segments"]:
        n = seg.num_quads
        extra = len(seg.outline) - 2 * (n + 1)
        s = int(seg.quad_strip[0])
        first = tab_first(sc, 4)[s]
        if extra:
            tabbed_curves |= {int(sc[s, d]) for d in (0, 1) if first[d]}
        # the diagonal has both ends on three-strip curves: holes, never tabs
        if s == 4:
            assert extra == 0 and seg.holes
    assert tabbed_curves and all(deg[g] == 2 for g in tabbed_curves)


def test_fabricate_network_files_keep_lengths(beam, tmp_path):
    res = fabricate(beam, options(joining="holes"), tmp_path)
    assert res.strips == 12 and res.segments >= 12 and res.sheets >= 1
    assert (tmp_path / "strips.svg").stat().st_size > 0 and (tmp_path / "supports.obj").stat().st_size > 0
    labels = re.findall(r">to ([^<]+)<", (tmp_path / "strips.svg").read_text())
    assert labels and all(len(t.split(",")) == 2 for t in labels)  # both other strips on the curve
    pts, groups = read_obj_groups(tmp_path / "strips_flat.obj")
    strips3d = beam.strips()
    for s in range(12):
        F = pts[np.array(groups[f"strip_{s}"])][..., :2]  # (M-1, 4, 2): A_j, B_j, B_j+1, A_j+1
        S = strips3d[s]
        Q = np.stack([S[:-1, 0], S[:-1, 1], S[1:, 1], S[1:, 0]], axis=1)
        flat = np.linalg.norm(F - np.roll(F, -1, axis=1), axis=-1)
        space = np.linalg.norm(Q - np.roll(Q, -1, axis=1), axis=-1)
        assert np.abs(flat - space).max() < 1e-9
    # supports: one node axis from the directrix to every graph vertex at every directrix vertex
    _, sgroups = read_obj_groups(tmp_path / "supports.obj")
    assert sum(k.startswith("support_") for k in sgroups) == beam.N
    axes = [ln for ln in (tmp_path / "supports.obj").read_text().splitlines() if ln.startswith("l ")]
    assert len(axes) == beam.M * beam.N


def test_network_group_names_match_between_tube_obj_and_flat_obj(tmp_path):
    from ctubes.runs.network import write_network_obj

    X = ctubes.sample_spline(ctubes.sample_curve("circle", 8)[:5], 30, closed=False)
    tubes = [ctubes.build_tube(X + [0, 0, z], ctubes.regular_polygon(4, 0.2)) for z in (0.0, 1.0)]
    res = fabricate(tubes, FabricationOptions(scale=40, formats=("obj",)), tmp_path)
    write_network_obj(tmp_path / "tube.obj", tubes)
    _, flat = read_obj_groups(tmp_path / "strips_flat.obj")
    _, solid = read_obj_groups(tmp_path / "tube.obj")
    strips = {g for g in solid if "_strip_" in g}
    assert strips == set(flat) and len(strips) == res.strips == 8
