"""Torsion-free support structures (Appendix C) and support patches as flat parts."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import ctubes
from _random_tubes import admissible_normals, smooth_directrix
from ctubes.errors import DegenerateConstructionError
from ctubes.fabrication import FabricationOptions
from ctubes.fabrication.layout import plan
from ctubes.fabrication.supports import (
    axis_beams,
    axis_coplanarity,
    edge_beams,
    node_axes,
    support_strips,
    write_supports_obj,
)
from ctubes.io.mesh import read_obj_groups


def random_tube(seed: int, nonplanar: bool):
    rng = np.random.default_rng(seed)
    M = int(rng.choice([24, 41]))
    X = smooth_directrix(rng, M, closed=bool(rng.integers(2)))
    n = int(rng.choice([3, 4, 6]))
    P = admissible_normals(rng, X, n if nonplanar else None, max_angle_deg=35.0)
    radius = 0.05 * float(np.linalg.norm(np.ptp(X, axis=0)))
    try:
        return ctubes.build_tube(X, ctubes.regular_polygon(n, radius), plane_normals=P,
                                 apex=rng.uniform(0.8, 1.2, size=M))
    except DegenerateConstructionError:
        return None


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nonplanar=st.booleans())
def test_node_axes_are_torsion_free(seed, nonplanar):
    tube = random_tube(seed, nonplanar)
    assume(tube is not None)
    A = node_axes(tube.directrix, tube.vertices)
    # Adjacent axes along t are coplanar ...
    assert axis_coplanarity(tube.directrix, tube.vertices) < 1e-9
    # ... and the axes of one cross-section all meet at its directrix vertex.
    assert np.array_equal(A[:, :, 0], np.broadcast_to(tube.directrix[:, None], A[:, :, 0].shape))
    assert np.allclose(A[:, :, 1], tube.vertices)
    # The support patches are developable: every quad planar.
    S = support_strips(tube.directrix, tube.vertices)
    quads = np.stack([S[:, :-1, 0], S[:, :-1, 1], S[:, 1:, 1], S[:, 1:, 0]], axis=2).reshape(-1, 4, 3)
    assert ctubes.quad_nonplanarity(quads).max() < 1e-9
    # Edge beams: their middle face is the support quad (planar), all faces planar boxes.
    B = edge_beams(tube.directrix, tube.vertices, 0.01, 0.02).reshape(-1, 8, 3)
    faces = B[:, [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]]
    assert ctubes.quad_nonplanarity(faces.reshape(-1, 4, 3)).max() < 1e-9


def test_axes_coplanarity_detects_torsion():
    tube = random_tube(7, False)
    V = tube.vertices.copy()
    V[5, 0] += 0.05 * np.linalg.norm(np.ptp(V, axis=(0, 1)))  # push one node off its support plane
    assert axis_coplanarity(tube.directrix, V) > 1e-4


def test_supports_obj(tmp_path):
    tube = random_tube(11, True)
    counts = write_supports_obj(tmp_path / "s.obj", tube.directrix, tube.vertices, 0.01, 0.02)
    P, groups = read_obj_groups(tmp_path / "s.obj")
    M, N = tube.M, tube.N
    assert counts == {"axes": M * N, "patch_quads": N * (M - 1), "edge_beams": (M - 1) * N, "axis_beams": M * N}
    assert [f"support_{i}" for i in range(N)] == [g for g in groups if g.startswith("support_")]
    assert sum(len(groups[f"support_{i}"]) for i in range(N)) == N * (M - 1)
    assert len(groups["edge_beams"]) == 6 * (M - 1) * N and len(groups["axis_beams"]) == 6 * M * N
    lines = [ln for ln in (tmp_path / "s.obj").read_text().splitlines() if ln.startswith("l ")]
    assert len(lines) == M * N
    a, b = (int(v) - 1 for v in lines[N + 1].split()[1:])
    assert np.allclose(P[a], tube.directrix[1]) and np.allclose(P[b], tube.vertices[1, 1])
    box = axis_beams(tube.directrix, tube.vertices, 0.01, 0.02)
    assert box.shape == (M, N, 8, 3)


def test_support_patches_as_flat_parts():
    X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 91, closed=True)
    tube = ctubes.build_tube(X, ctubes.regular_polygon(3, 0.3))
    data = plan(tube, FabricationOptions(tube_radius=20, supports=True, joining="tabs"))
    kinds = [fc.kind for fc in data["flat_chains"]]
    assert kinds.count("support") == 3
    supports = [s for s in data["segments"] if s.kind == "support"]
    assert supports and all(s.id.startswith("P") for s in supports)
    # Support parts carry their id but no tabs (nothing is glued along them).
    for s in supports:
        assert [lab.kind for lab in s.labels] == ["id"]
        assert len(s.outline) == len(s.body)
