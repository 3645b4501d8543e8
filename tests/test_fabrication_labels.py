"""The vectorized label collision tests agree with the one-pair separating-axes test."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ctubes.fabrication.geometry import box_corners
from ctubes.fabrication.labels import LabelPlacer, boxes_overlap, rectangles_overlap


def random_boxes(rng, k):
    return np.array([box_corners(rng.uniform(0, 10, 2), rng.uniform(-np.pi, np.pi), rng.uniform(0.2, 4),
                                 rng.uniform(0.2, 2)) for _ in range(k)])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 12), st.integers(1, 12))
def test_boxes_overlap_is_pairwise_rectangles_overlap(seed, k, m):
    rng = np.random.default_rng(seed)
    a, b = random_boxes(rng, k), random_boxes(rng, m)
    expected = np.array([[rectangles_overlap(x, y) for y in b] for x in a])
    assert np.array_equal(boxes_overlap(a, b), expected)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_collisions_check_every_box_placed(seed):
    rng = np.random.default_rng(seed)
    placer = LabelPlacer(np.zeros((2, 2, 2)), [], 1.0, 0.5)
    placer._boxes = list(random_boxes(rng, 14))
    probes = random_boxes(rng, 10)
    expected = [any(rectangles_overlap(p, o) for o in placer._boxes) for p in probes]
    assert [placer._collides(p) for p in probes] == expected
