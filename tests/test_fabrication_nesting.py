"""Nesting around the packers: the nesting cache, sheets cut from a sparrow strip, and the rows of the cuts
re-checked by nesting (issues 12 and 17)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from ctubes.fabrication import layout, nestcache, sparrow
from ctubes.fabrication import nest as nest_module
from ctubes.fabrication.nestcache import folder as cache_folder
from ctubes.fabrication.options import FabricationOptions

SQUARE = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)


def counting_nest(monkeypatch):
    """Count the nestings actually computed (cache misses)."""
    calls = []
    real = nest_module._nest

    def counted(*args):
        calls.append(args)
        return real(*args)

    monkeypatch.setattr(nest_module, "_nest", counted)
    return calls


def test_a_nesting_is_read_back_from_the_cache_not_computed_again(monkeypatch, tmp_path):
    monkeypatch.setattr(nestcache, "folder", lambda: tmp_path)
    calls = counting_nest(monkeypatch)
    parts = [SQUARE, SQUARE + 0.5, SQUARE * 0.8]
    first = nest_module.nest(parts, 25, 12, 1, engine="raster")
    again = nest_module.nest([P + 1e-9 for P in parts], 25, 12, 1, engine="raster")  # round-off: still a hit
    assert again == first and len(calls) == 1
    assert len(list(tmp_path.glob("*.json"))) == 1
    for change in (dict(gap=1.5), dict(seed=1), dict(rotation="grain"), dict(height=13.0)):
        args = {"width": 25.0, "height": 12.0, "gap": 1.0, **change}
        nest_module.nest(parts, args.pop("width"), args.pop("height"), args.pop("gap"), engine="raster", **args)
    nest_module.nest([SQUARE, SQUARE + 0.5, SQUARE * 0.7], 25, 12, 1, engine="raster")
    assert len(calls) == 6  # every other input names another nesting


def test_a_damaged_cache_file_is_nested_again_and_replaced(monkeypatch, tmp_path):
    monkeypatch.setattr(nestcache, "folder", lambda: tmp_path)
    calls = counting_nest(monkeypatch)
    first = nest_module.nest([SQUARE, SQUARE], 25, 12, 1, engine="raster")
    (path,) = tmp_path.glob("*.json")
    for damage in ("[[0, 0.0", "[[0, 0.0, 1.0, 2.0]]", '{"a": 1}'):  # cut short, one part short, not a list
        path.write_text(damage)
        assert nest_module.nest([SQUARE, SQUARE], 25, 12, 1, engine="raster") == first
    assert len(calls) == 4
    assert nest_module.nest([SQUARE, SQUARE], 25, 12, 1, engine="raster") == first and len(calls) == 4


def test_the_nesting_cache_lives_beside_the_compilation_cache_and_turns_off_with_it(monkeypatch, tmp_path):
    monkeypatch.setenv("CTUBES_CACHE_DIR", str(tmp_path))
    assert cache_folder() == tmp_path / "nesting"
    monkeypatch.setenv("CTUBES_CACHE_DIR", "off")
    assert cache_folder() is None
    monkeypatch.setattr(nestcache, "folder", cache_folder)
    calls = counting_nest(monkeypatch)
    for _ in range(2):
        nest_module.nest([SQUARE], 25, 12, 1, engine="raster")
    assert len(calls) == 2


def boxes(*spans, height=10.0):
    return {k: shapely.box(x0, 0.0, x1, height) for k, (x0, x1) in enumerate(spans)}


def test_a_sheet_cut_from_a_strip_leaves_the_rest_in_one_window_when_it_can():
    # The fullest 100-wide window is the middle one (parts 1 and 2), but it leaves parts 0 and 3 at both ends;
    # the window of parts 0 and 1 leaves 2 and 3 together: two sheets from one strip.
    polys = boxes((0, 30), (31, 80), (81, 130), (131, 160))
    x0, keys = sparrow._best_window(polys, 100.0 + 2e-3, 1e-3)
    assert sorted(keys) == [0, 1] and x0 == pytest.approx(-1e-3)
    assert sorted(sparrow._best_window(boxes((5, 40), (45, 90)), 100.0, 1.0)[1]) == [0, 1]  # the strip fits


def test_what_a_strip_leaves_in_one_window_moves_to_the_sheet_start():
    shapes = [SQUARE - 5.0] * 3  # centred 10 x 10 squares
    placed = {0: (0.0, (60.0, 5.0)), 2: (np.pi / 2, (75.0, 5.0))}
    moved = sparrow._one_window(placed, shapes, 40.0, 1.0)
    assert moved[0][1] == pytest.approx((6.0, 5.0)) and moved[2][1] == pytest.approx((21.0, 5.0))
    assert sparrow._one_window(placed, shapes, 26.0, 1.0) is None  # spans 25 + 2 of room


@pytest.mark.skipif(not sparrow.available(), reason="spyrrow is not installed")
@pytest.mark.sparrow
def test_two_sheets_from_one_solve_and_the_last_by_the_cheaper_packer(monkeypatch):
    solves = []
    real = sparrow._solve
    monkeypatch.setattr(sparrow, "_solve", lambda *a, **k: solves.append(a[1]) or real(*a, **k))
    W, H, gap = 25.0, 12.0, 1.0
    out = sparrow.sparrow_nest([SQUARE] * 3, W, H, gap, [None] * 3, time_limit=20, seed=0)
    assert sorted(s for s, _, _ in out) == [0, 0, 1] and len(solves) == 1
    # Five squares: the strip leaves three at both ends of the cut sheet; the cheaper packer takes them.
    asked = []
    one_sheet = lambda keys: asked.append(keys) or [(0.0, (12.0 * i, 0.0)) for i in range(len(keys))]  # noqa: E731
    solves.clear()
    out = sparrow.sparrow_nest([SQUARE] * 5, 2 * W, H, gap, [None] * 5, time_limit=20, seed=0, last_sheet=one_sheet)
    assert len(solves) == 1 and sorted(s for s, _, _ in out) in ([0, 0, 0, 0, 1], [0, 0, 0, 1, 1])
    if asked:
        assert all(out[k][0] == 1 and out[k][2] == (12.0 * i, 0.0) for i, k in enumerate(asked[0]))


def small_tube():
    import ctubes

    X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 91, closed=True)
    return ctubes.build_tube(X, ctubes.regular_polygon(3, 0.3))


def test_the_rows_of_the_cuts_are_rechecked_by_nesting_when_the_sheets_exceed_the_area_bound(monkeypatch):
    """Boxes cannot see curved parts nest into each other; when nesting needs more sheets than the parts' area
    does, every row count is cut and nested too, and the fewest sheets win (here: more, shorter parts)."""
    counts = []

    def fake_pack(segments, options):  # one sheet only for more (shorter) parts than the segmenter chose
        counts.append(len(segments))
        sheets = 1 if len(segments) > counts[0] else 2
        for k, seg in enumerate(segments):
            seg.angle, seg.offset, seg.sheet = 0.0, (0.0, 0.0), k % sheets
        return sheets

    monkeypatch.setattr(layout, "pack_segments", fake_pack)
    monkeypatch.setattr(layout, "uses_sparrow", lambda engine: engine != "raster")
    opts = FabricationOptions(tube_radius=10.0, formats=("svg",))
    res = layout.plan(small_tube(), opts)["result"]
    assert len(counts) > 1 and len(set(counts)) == len(counts)  # each row count cut differently, nested once
    assert res.sheets == 1 and res.segments == counts[-1] > counts[0]
    for fixed in (dict(segment_rows=1), dict(nesting="raster")):
        counts.clear()
        layout.plan(small_tube(), FabricationOptions(**{**opts.to_dict(), **fixed}))
        assert len(counts) == 1  # the user's choice (or no sparrow) stands


@pytest.mark.slow
@pytest.mark.sparrow
@pytest.mark.skipif(not sparrow.available(), reason="spyrrow is not installed")
def test_fig9_2_at_a_real_size_nests_on_one_sheet():
    """Issue 12: the Fig. 9 integer closure at a 12 mm tube radius on one 600 x 400 mm sheet (its six C-shaped
    segments need two; cut in three rows they nest on one), margin, spacing and kerf kept."""
    from _fabmodels import tubes

    opts = FabricationOptions(tube_radius=12.0, nesting="auto", formats=("svg",))
    data = layout.plan(tubes("fig9-2")[0], opts)
    assert data["result"].sheets == 1
    W, H, reserve = layout._usable(opts)
    placed = [shapely.Polygon(layout.transform(seg.outline, seg.angle, seg.offset)) for seg in data["segments"]]
    area = shapely.box(opts.margin, opts.margin + reserve, opts.margin + W, opts.margin + reserve + H)
    assert all(area.contains(g) for g in placed)
    gaps = [shapely.distance(a, b) for i, a in enumerate(placed) for b in placed[i + 1:]]
    assert min(gaps) >= opts.spacing + opts.kerf - 1e-9
