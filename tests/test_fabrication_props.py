"""Properties of whole fabrication plans on random tubes: labels inside parts, parts inside sheets, apart."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import ctubes
from _random_tubes import admissible_normals, smooth_directrix
from ctubes.errors import DegenerateConstructionError
from ctubes.fabrication import FabricationOptions
from ctubes.fabrication.drawing import transform
from ctubes.fabrication.geometry import points_in_polygon, segments_cross
from ctubes.fabrication.layout import plan


def is_simple(P) -> bool:
    a, b = P, np.roll(P, -1, axis=0)
    size = float(np.ptp(P, axis=0).max())
    cross = segments_cross(a, b, a, b, eps=1e-9 * size)
    return not cross.any()


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), joining=st.sampled_from(["none", "tabs", "zipper", "holes"]),
       rotation=st.sampled_from(["free", "grain"]))
def test_random_plans(seed, joining, rotation):
    rng = np.random.default_rng(seed)
    M = 41
    X = smooth_directrix(rng, M, closed=bool(rng.integers(2)))
    n = int(rng.choice([3, 4]))
    try:
        tube = ctubes.build_tube(X, ctubes.regular_polygon(n, 0.05 * float(np.linalg.norm(np.ptp(X, axis=0)))),
                                 plane_normals=admissible_normals(rng, X, n, 30.0))
    except DegenerateConstructionError:
        assume(False)
    # Gluing edges running backwards (eq. (8)) fold the flat strip over itself: not fabricable as is.
    assume(tube.metrics()["min_gluing_edge_length"] > 0)
    opts = FabricationOptions(tube_radius=float(rng.uniform(10, 25)), sheet_width=300, sheet_height=200,
                              joining=joining, rotation=rotation, tick_every=3)
    data = plan(tube, opts)
    assume(not any(o["kind"] == "fold" for o in data["result"].overlaps))
    segs = data["segments"]
    assert sum(s.num_quads for s in segs if s.kind == "strip") == tube.num_strips * (M - 1)
    for s in segs:
        # Tabs never overlap their own part: the cut outline is a simple polygon.
        assert is_simple(s.outline), s.id
        for lab in s.labels:
            box = lab.box()
            assert points_in_polygon(box, s.body).all()
            assert not segments_cross(box, np.roll(box, -1, axis=0), s.outline, np.roll(s.outline, -1, axis=0)).any()
    placed = [(s.sheet, transform(s.outline, s.angle, s.offset)) for s in segs]
    reserve = opts.calibration_square + opts.spacing
    for _, P in placed:
        assert P[:, 0].min() >= opts.margin - 1e-6 and P[:, 0].max() <= opts.sheet_width - opts.margin + 1e-6
        assert P[:, 1].min() >= opts.margin + reserve - 1e-6
        assert P[:, 1].max() <= opts.sheet_height - opts.margin + 1e-6
    for a in range(len(placed)):
        for b in range(a + 1, len(placed)):
            (sa, A), (sb, B) = placed[a], placed[b]
            if sa != sb or (A.max(axis=0) < B.min(axis=0)).any() or (B.max(axis=0) < A.min(axis=0)).any():
                continue
            assert not segments_cross(A, np.roll(A, -1, axis=0), B, np.roll(B, -1, axis=0)).any()
            assert not points_in_polygon(A, B).any() and not points_in_polygon(B, A).any()


def test_folded_strip_is_reported():
    # This random tube has gluing edges running backwards (eq. (8) negative): its flat strips fold over.
    rng = np.random.default_rng(1)
    X = smooth_directrix(rng, 41, closed=bool(rng.integers(2)))
    n = int(rng.choice([3, 4]))
    tube = ctubes.build_tube(X, ctubes.regular_polygon(n, 0.05 * float(np.linalg.norm(np.ptp(X, axis=0)))),
                             plane_normals=admissible_normals(rng, X, n, 30.0))
    assert tube.metrics()["min_gluing_edge_length"] < 0
    res = plan(tube, FabricationOptions(tube_radius=15, sheet_width=300, sheet_height=200))["result"]
    folds = [o for o in res.overlaps if o["kind"] == "fold"]
    assert folds and all(o["count"] >= 1 and not o["split"] for o in folds)
    assert any("edge of regression" in w for w in res.warnings)
