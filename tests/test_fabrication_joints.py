"""Joints, checked on the written SVG (issue 12): tabs and slits pair up, holes have their partners, necks
match slit insets, segment ends are joined and name each other, slits are as wide as the material."""

from __future__ import annotations

import numpy as np
import pytest

from _fabcheck import joints, match_segments, pair_tabs_and_slits, read_svg, to_flat
from _fabmodels import made_with
from ctubes.fabrication.topology import curve_degrees, side_curves

MODELS = ["lamp", "fig9-2", "fig21"]


def _joints(model, joining, **extra):
    opts, data, out, tubes = made_with(model, joining=joining, **extra)
    elements = read_svg(out / "strips.svg")
    return opts, data, elements, tubes, joints(elements, data["segments"], tubes, data["result"].scale,
                                               opts.tab_width)


@pytest.mark.parametrize("model", MODELS)
def test_every_zipper_tab_has_its_slit_and_the_neck_matches_the_inset(model):
    opts, data, _, _, (tabs, slits, holes) = _joints(model, "zipper")
    assert len(tabs) > 20
    unpaired_tabs, unpaired_slits, worst = pair_tabs_and_slits(tabs, slits, tol=0.2)
    assert (unpaired_tabs, unpaired_slits) == (0, 0)
    assert worst < 0.1  # mm: neck height minus slit inset
    assert all(abs(h - 0.5 * opts.tab_width).max() < 0.1 for h, *_ in tabs)


@pytest.mark.parametrize("model", MODELS)
def test_every_hole_has_a_partner_on_every_other_strip_of_its_curve(model):
    _, data, _, tubes, (_, _, holes) = _joints(model, "holes")
    assert len(holes) > 50
    X = np.array([h[0] for h in holes])
    degree = [curve_degrees(side_curves(t), t.N) for t in tubes]
    for x, (t, strip), _seg in holes:
        near = np.flatnonzero(np.linalg.norm(X - x, axis=1) < 0.2)
        on = {holes[k][1] for k in near}
        assert len(on) >= 2 and all(o[0] == t for o in on)
        assert len(on) == degree[t][side_curves(tubes[t])[strip]].min()


@pytest.mark.parametrize("model", MODELS)
def test_glue_tabs_never_meet_a_tab_on_the_partner(model):
    opts, data, _, _, (tabs, _, _) = _joints(model, "tabs")
    assert len(tabs) > 20
    mid = np.array([f.mean(axis=0) for _, f, _, _ in tabs])
    half = np.array([0.5 * np.linalg.norm(f[1] - f[0]) for _, f, _, _ in tabs])
    curve = [c for *_, c in tabs]
    d = np.linalg.norm(mid[:, None] - mid[None], axis=2)
    same = np.array([[a == b for b in curve] for a in curve])
    np.fill_diagonal(same, False)
    # two tabs on one gluing curve would cover each other: their stretches of the curve never overlap
    assert not (same & (d < 0.95 * (half[:, None] + half[None]))).any()


def test_segment_ends_get_an_end_tab_and_name_their_neighbours():
    opts, data, out, tubes = made_with("lamp", joining="zipper")
    segs = [s for s in data["segments"] if s.kind == "strip"]
    assert len(segs) == 7
    elements = read_svg(out / "strips.svg")
    parts = match_segments(elements, data["segments"])
    texts = [(d[0], d[1], d[5], k) for _, kind, k, d in elements if kind == "text"]
    for i, seg in parts.items():
        if seg.kind != "strip":
            continue
        # The lamp is one closed strip: every segment has a segment before and after it.
        assert seg.prev >= 0 and seg.next >= 0
        P = to_flat(seg, elements[i][3][0])
        R = seg.rulings
        end = R[-1].mean(axis=0)
        along = end - R[-2].mean(axis=0)
        beyond = (P - end) @ (along / np.linalg.norm(along))
        assert beyond.max() > 0.5 * opts.tab_width * 0.25  # the end tab reaches past the end ruling
        mine = {t for x, y, t, k in texts if k == seg.sheet and _inside(elements[i][3][0], (x, y))}
        want = {f"{data['segments'][seg.prev].id} ->", f"-> {data['segments'][seg.next].id}"}
        assert want <= mine
    a1 = [s for s in segs if s.id == "A1"][0]
    assert {data["segments"][a1.prev].id, data["segments"][a1.next].id} == {"A2", "A7"}


def _inside(poly, p) -> bool:
    from matplotlib.path import Path

    return bool(Path(poly).contains_point(p))


def test_splice_plates_are_parts_that_bridge_each_cut():
    opts, data, out, tubes = made_with("lamp", joining="zipper", end_joint="splice")
    segs = data["segments"]
    strips = [s for s in segs if s.kind == "strip"]
    plates = [s for s in segs if s.kind == "splice"]
    assert len(plates) == len(strips) == 7  # a closed strip cut 7 times
    S3 = tubes[0].strips()
    for p in plates:
        a, b = p.id.split("+")
        sa = [s for s in strips if s.id == a][0]
        assert segs[sa.next].id == b
        # The plate is the strip across the cut: quads at the end of a, then quads at the start of b ...
        quads = list(zip(p.quad_strip.tolist(), p.quad_j.tolist(), strict=True))
        end_a = list(zip(sa.quad_strip.tolist(), sa.quad_j.tolist(), strict=True))
        sb = segs[sa.next]
        start_b = list(zip(sb.quad_strip.tolist(), sb.quad_j.tolist(), strict=True))
        k = next(i for i, q in enumerate(quads) if q not in end_a)
        assert k >= 1 and quads[:k] == end_a[-k:] and quads[k:] == start_b[:len(quads) - k]
        # ... and congruent to them (every ruling and side edge keeps its 3D length).
        R = p.rulings
        scale = data["result"].scale
        r3 = np.linalg.norm(S3[p.quad_strip, p.quad_j, 1] - S3[p.quad_strip, p.quad_j, 0], axis=1) * scale
        assert np.allclose(np.linalg.norm(R[:-1, 1] - R[:-1, 0], axis=1), r3, rtol=1e-9)
    elements = read_svg(out / "strips.svg")
    ids = {d[5] for _, kind, _, d in elements if kind == "text"}
    assert {p.id for p in plates} <= ids
    assert len(match_segments(elements, segs)) == len(segs)


def test_slits_are_as_wide_as_the_material():
    opts, data, out, tubes = made_with("lamp", joining="zipper", thickness=1.5)
    elements = read_svg(out / "strips.svg")
    slits = [d[0] for layer, kind, _, d in elements if layer == "cut_inner" and kind == "path"]
    assert len(slits) > 20
    for P in slits:
        assert np.allclose(P[0], P[-1]) or len(P) == 4  # closed
        widths = [np.linalg.norm(P[3] - P[0]), np.linalg.norm(P[2] - P[1])]
        assert np.allclose(widths, 1.5, atol=1e-3)
    # still paired with their tabs
    tabs, sl, _ = joints(elements, data["segments"], tubes, data["result"].scale, opts.tab_width)
    assert pair_tabs_and_slits(tabs, sl)[:2] == (0, 0)


def test_end_neighbour_text_is_near_the_cut():
    opts, data, out, tubes = made_with("lamp", joining="zipper")
    for seg in data["segments"]:
        for lab in seg.labels:
            if lab.kind == "end":
                R = seg.rulings
                d = min(np.linalg.norm(np.array([lab.x, lab.y]) - R[r].mean(axis=0)) for r in (0, -1))
                assert d < 0.25 * np.linalg.norm(np.diff(R.mean(axis=1), axis=0), axis=1).sum()

