"""Rigid folding of rhombic zig-zag M-tubes (Fig. 19): rigid faces, flat end state, closed form, rendering."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import ctubes
from ctubes.core.curves import curve_function
from ctubes.errors import InvalidInputError
from ctubes.variants.folding import (
    flatness,
    fold_lobes,
    folding_motion,
    folding_summary,
    max_face_nonplanarity,
    motion_self_intersections,
    render_folding,
    rhombic_profile,
    rigidity_error,
    split_lobes,
    zigzag_directrix,
)


def planar_zigzag_tube(edges=6, angle=np.pi / 2):
    line = np.c_[np.linspace(0, edges, edges + 1), np.zeros(edges + 1), np.zeros(edges + 1)]
    X = zigzag_directrix(line, 0.3, direction=[0, 0, 1])
    # Diagonal (1, 3) normal to the zig-zag's plane: it collapses and the tube lies flat in that plane.
    return ctubes.build_tube(X, rhombic_profile(0.25, angle), up=[0, 1, 0])


@pytest.fixture(scope="module")
def planar_motion():
    return folding_motion(planar_zigzag_tube(), np.linspace(1, 0, 13))


def test_planar_zigzag_folds_rigidly_to_flat(planar_motion):
    m = planar_motion
    assert m.complete, m.message
    assert m.constraint_error.max() < 1e-8
    assert max_face_nonplanarity(m) < 1e-8
    assert flatness(m.frames[-1]) < 1e-10
    assert flatness(m.frames[0]) > 0.02  # it really moved (0.028 designed, relative to the 6.1 long tube)
    tube = planar_zigzag_tube()
    assert rigidity_error(tube.vertices, m.frames[-1]) < 1e-8
    assert all(n == 0 for n in motion_self_intersections(m)[:-1])  # the flat end state only has contact


def test_planar_motion_matches_the_closed_form(planar_motion):
    """Each joint keeps w tan(beta): w the in-plane rhombus half-diagonal across the prism, 2 beta the turn."""
    invariants = []
    for F in planar_motion.frames:
        centre = F.mean(axis=1)  # the section at a bisecting joint is a parallelogram centred on the directrix
        e = np.diff(centre, axis=0)
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        beta = 0.5 * np.arccos(np.clip(np.sum(e[1:] * e[:-1], axis=1), -1, 1))
        # At the joint the section's in-plane diagonal is 2 w / cos(beta); so w tan(beta) = |d| sin(beta) / 2.
        diag = np.linalg.norm(F[1:-1, 0] - F[1:-1, 2], axis=1)
        invariants.append(0.5 * diag * np.sin(beta))
    invariants = np.array(invariants)
    np.testing.assert_allclose(invariants, invariants[:1].repeat(len(invariants), 0), rtol=1e-9)
    # ... while the turning angles really change from the designed state to the flat one.
    first, last = planar_motion.frames[0].mean(axis=1), planar_motion.frames[-1].mean(axis=1)
    assert np.abs(np.linalg.norm(first[2] - first[0]) - np.linalg.norm(last[2] - last[0])) > 0.05


def trefoil_zigzag_tube():
    f, _ = curve_function("trefoil")
    base = np.array(f(np.linspace(0, 1, 37)))
    base[-1] = base[0]
    X = zigzag_directrix(base, 0.25)
    up = np.cross(X[1] - X[0], X[0] - base[0])
    return ctubes.build_tube(X, rhombic_profile(0.35), up=up)


def test_trefoil_zigzag_lobe_folds_rigidly_without_self_intersection():
    """Fig. 19: a zig-zag around a trefoil, split in three lobes that fold independently."""
    tube = trefoil_zigzag_tube()
    motions = fold_lobes(tube, 3, np.linspace(1, 0.5, 6))
    summary = folding_summary(motions)
    assert summary["complete"] and summary["self_intersecting_frames"] == 0
    assert summary["max_rigidity_error"] < 1e-8 and summary["max_face_nonplanarity"] < 1e-8
    for lobe, m in zip(split_lobes(tube.vertices, 3), motions, strict=True):
        assert m.complete, m.message
        assert m.constraint_error.max() < 1e-8
        assert max_face_nonplanarity(m) < 1e-8
        assert motion_self_intersections(m) == [0] * 6
        assert rigidity_error(lobe, m.frames[-1]) < 1e-8
        assert np.abs(m.frames[-1] - m.frames[0]).max() > 0.05


def test_non_planar_zigzag_stops_at_its_limit_point():
    """Off a plane this lobe's driving diagonal cannot reach 0: the motion turns back and says so."""
    lobe = split_lobes(trefoil_zigzag_tube().vertices, 3)[0]
    m = folding_motion(lobe, np.linspace(1, 0, 11), closed_generatrix=True)
    assert not m.complete and "turns back" in m.message
    assert 3 <= len(m.frames) < 11 and m.constraint_error.max() < 1e-8
    assert np.abs(m.frames[-1] - m.frames[0]).max() > 0.1  # it did fold a good part of the way


def test_render_frames_and_gif(tmp_path, planar_motion):
    images = render_folding(planar_motion, tmp_path / "frames", tmp_path / "fold.gif", size=(160, 120))
    assert len(images) == len(planar_motion.frames)
    assert len(list((tmp_path / "frames").glob("frame_*.png"))) == len(planar_motion.frames)
    with Image.open(tmp_path / "fold.gif") as gif:
        assert gif.n_frames == 2 * len(planar_motion.frames) - 2
    # The first and the flat frame differ visibly.
    a, b = (np.asarray(im.convert("L"), dtype=float) for im in (images[0], images[-1]))
    assert np.abs(a - b).mean() > 1.0


def test_validation():
    tube = planar_zigzag_tube()
    with pytest.raises(InvalidInputError, match="fold_parameters"):
        folding_motion(tube, [0.5, 0.2])
    with pytest.raises(InvalidInputError, match="diagonal"):
        folding_motion(tube, diagonal=(1, 1))
    with pytest.raises(InvalidInputError, match="closed_generatrix"):
        folding_motion(tube.vertices)
    with pytest.raises(InvalidInputError, match="even number of edges"):
        zigzag_directrix(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 0.0]]), 0.1)
    with pytest.raises(InvalidInputError, match="equal lobes"):
        split_lobes(tube.vertices, 4)


@pytest.mark.slow
def test_fig19_design_lobes_fold_rigidly_without_self_intersection(tmp_path):
    """The optimized Fig. 19 design (closure, 3-fold symmetry): its three congruent lobes fold apart cleanly."""
    from ctubes.design import load_design
    from ctubes.io.mesh import read_obj_groups
    from ctubes.runs.pipeline import run_design

    run_design(load_design("fig19-accordion"), tmp_path, quiet=True, fabrication=False)
    points, _ = read_obj_groups(tmp_path / "tube.obj")
    V = points[:13 * 4].reshape(13, 4, 3)
    lobes = split_lobes(V, 3)
    dist = [np.linalg.norm(L.reshape(-1, 3)[:, None] - L.reshape(-1, 3)[None], axis=-1) for L in lobes]
    assert max(np.abs(dist[0] - d).max() for d in dist[1:]) < 1e-3  # congruent lobes
    motions = fold_lobes(V, 3, np.linspace(1, 0, 21), closed_generatrix=True)
    summary = folding_summary(motions)
    print(f"\nFig. 19 lobes: {summary}; {motions[0].message}")
    assert summary["max_rigidity_error"] < 1e-8 and summary["max_face_nonplanarity"] < 1e-8
    assert summary["self_intersecting_frames"] == 0
    assert all(len(m.frames) >= 19 for m in motions)  # folds to 10 % of the diagonal or further
