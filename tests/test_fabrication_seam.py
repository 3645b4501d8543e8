"""A closed chain (a loop across the seam of a closed tube) is cut cyclically: the seam is just one of the cuts."""

from __future__ import annotations

import numpy as np
import pytest

import ctubes
from ctubes.core.metrics import closure_report
from ctubes.fabrication import FabricationOptions, layout
from ctubes.fabrication.flatobj import strip_rulings_from_chain


def looped_tube(M=61, N=3, shift=1):
    """A prism round a circle whose end meets its start with cyclic ``shift``: one chain of all N strips.

    The directrix is sampled unevenly so that quads differ in length and where the loop is
    opened matters. (Not developable: only the chaining and cutting logic is tested on it.)
    """
    u = np.linspace(0, 1, M)
    t = 2 * np.pi * (u + 0.08 * np.sin(2 * np.pi * u))
    X = np.c_[3 * np.cos(t), 3 * np.sin(t), 0 * t]
    normal = np.c_[np.cos(t), np.sin(t), 0 * t]
    binormal = np.tile([0.0, 0.0, 1.0], (M, 1))
    ang = 2 * np.pi * np.arange(N)[None] / N + 2 * np.pi * shift / N * (t / (2 * np.pi))[:, None]
    V = X[:, None] + 0.5 * (np.cos(ang)[..., None] * normal[:, None] + np.sin(ang)[..., None] * binormal[:, None])
    X[-1] = X[0]
    V[-1] = np.roll(V[0], -shift, axis=0)
    return ctubes.Tube(directrix=X, vertices=V, plane_normals=np.tile([0, 0, 1.0], (M, 1)), apex=np.ones(M))


@pytest.fixture(scope="module")
def tube():
    T = looped_tube()
    assert closure_report(T.vertices)["best_shift"] == 1
    return T


def midline_length(R) -> float:
    return float(np.linalg.norm(np.diff(np.asarray(R).mean(axis=1), axis=0), axis=1).sum())


def chain_length(tube, options, scale) -> float:
    (fc,), _, _ = layout.unroll_chains(tube, options)
    assert fc.chain.loop and len(fc.chain.strips) == 3
    # each quad's flat image is the same wherever the chain is opened: the sum over quads is the loop's length
    mid = 0.5 * (fc.flat_far.sum(axis=1) - fc.flat_near.sum(axis=1))
    return scale * float(np.linalg.norm(mid, axis=1).sum())


def test_closed_chain_cut_into_exactly_the_requested_segments(tube):
    opts = FabricationOptions(scale=10.0, sheet_width=2000, sheet_height=2000, segments=7, joining="tabs",
                              tick_every=5)
    out = layout.plan(tube, opts)
    segs = out["segments"]
    assert out["result"].chains == 1 and len(segs) == 7
    lengths = [midline_length(s.rulings) for s in segs]
    assert sum(lengths) == pytest.approx(chain_length(tube, opts, 10.0), rel=1e-9)
    # every 3D quad in exactly one segment
    Q = [(int(s_), int(j)) for s in segs for s_, j in zip(s.quad_strip, s.quad_j, strict=True)]
    assert len(Q) == len(set(Q)) == 3 * (tube.M - 1)


def neighbour_table(segs, tube):
    """(strip, j) -> (segment index, its side-0 and side-1 neighbour segment indices)."""
    table = {}
    for k, s in enumerate(segs):
        for q, (s_, j) in enumerate(zip(s.quad_strip, s.quad_j, strict=True)):
            table[int(s_), int(j)] = (k, int(s.neighbours[0][q]), int(s.neighbours[1][q]))
    return table


@pytest.mark.parametrize("extra", [dict(segments=7), dict(max_segment_length=81.8644)])
def test_neighbour_labels_match_across_the_former_seam(tube, extra):
    opts = FabricationOptions(scale=10.0, sheet_width=2000, sheet_height=2000, joining="tabs", **extra)
    segs = layout.plan(tube, opts)["segments"]
    table = neighbour_table(segs, tube)
    N, M = tube.N, tube.M
    for (s_, j), (k, left, right) in table.items():
        # side 1 of strip s is glued to side 0 of strip s + 1, quad by quad
        assert table[(s_ + 1) % N, j][0] == right and table[(s_ - 1) % N, j][0] == left
        assert table[(s_ + 1) % N, j][1] == k
    # the labels say so: "to X" for every neighbour segment along each side, including the seam quads
    for s in segs:
        texts = {lab.text for lab in s.labels if lab.kind == "neighbour"}
        wanted = {"to " + segs[n].id for side in (0, 1) for n in set(s.neighbours[side].tolist()) if n >= 0}
        assert texts <= wanted and texts, (s.id, texts, wanted)
    seam = [table[s_, M - 2][0] for s_ in range(N)] + [table[s_, 0][0] for s_ in range(N)]
    assert all(0 <= k < len(segs) for k in seam)


def test_loop_is_opened_where_fewer_segments_fit(tube):
    # From the seam this limit needs 8 segments; opened 14 quads further on, 7 do.
    ml = 81.8644
    opts = FabricationOptions(scale=10.0, sheet_width=2000, sheet_height=2000, max_segment_length=ml,
                              joining="tabs")
    segs = layout.plan(tube, opts)["segments"]
    assert len(segs) == 7
    assert max(midline_length(s.rulings) for s in segs) <= ml * (1 + 1e-12)
    first = segs[0]
    assert (int(first.quad_strip[0]), int(first.quad_j[0])) != (0, 0)  # not opened at the seam
    assert any(np.any(np.diff(s.quad_j) < 0) for s in segs)  # one segment runs across the former seam


def test_flat_strip_of_a_reopened_loop_is_one_congruent_piece(tube):
    opts = FabricationOptions(scale=10.0, max_segment_length=81.8644)
    (fc,), _, _ = layout.unroll_chains(tube, opts)
    moved = layout._restart(fc, 14)
    for s in range(3):
        a = strip_rulings_from_chain(fc.flat_near, fc.flat_far, fc.quad_strip, s, fc.quad_j).reshape(-1, 2)
        b = strip_rulings_from_chain(moved.flat_near, moved.flat_far, moved.quad_strip, s, moved.quad_j).reshape(-1, 2)
        da = np.linalg.norm(a[:, None] - a[None], axis=-1)
        db = np.linalg.norm(b[:, None] - b[None], axis=-1)
        assert np.abs(da - db).max() < 1e-9 * da.max()
