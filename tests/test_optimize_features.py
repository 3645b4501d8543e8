"""End-to-end behaviour of less common features: mirror symmetry, surface fit, Ctrl-C, Fig. 11 scaling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ctubes
from ctubes import regular_polygon
from ctubes.design import load_design, stages, tube_params
from ctubes.optimize import Stage, Symmetry, Term, TubeParams, optimize

TABLE1 = Path(__file__).resolve().parent.parent / "benchmarks" / "table1"


def arch(K=8, M=41) -> TubeParams:
    """An open arch symmetric about the plane x = 0 (traversed from x < 0 to x > 0)."""
    s = np.linspace(-1.0, 1.0, K)
    Q = np.c_[1.5 * s, np.zeros(K), 1 - s**2] + np.c_[np.zeros(K), 0.2 * np.sin(np.pi * s) ** 2, np.zeros(K)]
    return TubeParams(Q, False, M, regular_polygon(4, 0.1))


def test_mirror_symmetry_is_kept_by_the_optimizer():
    p = arch()
    sym = Symmetry("mirror", plane_normal=(1.0, 0.0, 0.0))
    target = p.directrix() * [1.0, 1.0, 1.3]  # taller arch, still symmetric
    stage = Stage("m", ["control_points", "plane_normals", "apex"], symmetry=sym, max_iterations=25,
                  terms=[Term("pointwise_fit", 1.0, {"target": target.tolist()}), Term("normal_smoothness", 0.1),
                         Term("apex_smoothness", 0.1), Term("unit_normals")])
    r = optimize(p.replace(plane_normals=ctubes.bisector_normals(p.directrix())), stage, progress=False)
    assert r.terms["pointwise_fit"] < 0.5 * r.history[0]["terms"]["pointwise_fit"]
    X = r.params.directrix()
    np.testing.assert_allclose(sym.transform_points(X), X[::-1], atol=1e-12)
    a = r.params.apex
    np.testing.assert_allclose(a[1:] * a[1:][::-1], 1.0, atol=1e-12)  # mirrored steps: 1 / a
    assert ctubes.max_quad_nonplanarity(r.params.tube().vertices) < 1e-10


def test_surface_term_pulls_a_strip_onto_a_plane():
    # a ring of triangles in the plane z = 0; theta alone can make strip 0 lie in the plane z = inradius
    inradius = 0.15
    plane = [[-3.0, -3.0, inradius], [3.0, -3.0, inradius], [3.0, 3.0, inradius], [-3.0, 3.0, inradius]]
    p = TubeParams.from_curve("circle", 8, 25, regular_polygon(3, 0.3), radius=2.0, theta=0.3)
    stage = Stage("s", ["theta"], max_iterations=50,
                  terms=[Term("surface", 1.0, {"vertices": plane, "faces": [[0, 1, 2], [0, 2, 3]], "curves": [0, 1]})])
    start = optimize(p, Stage("s0", ["theta"], max_iterations=0, terms=stage.terms), progress=False)
    r = optimize(p, stage, progress=False)
    assert start.terms["surface"] > 1e-3
    assert r.terms["surface"] < 1e-12
    tube = r.params.tube()
    np.testing.assert_allclose(tube.vertices[:, :2, 2], inradius, atol=1e-5)


def test_keyboard_interrupt_keeps_the_best_state():
    p = TubeParams.from_curve("trefoil", 18, 199, regular_polygon(3, 0.3))
    stage = Stage("k", ["control_points"], terms=[Term("target_fit"), Term("closure", 100.0)],
                  symmetry=Symmetry("rotation", 3), max_iterations=50)

    def ctrl_c(k, params, info):
        if k == 2:
            raise KeyboardInterrupt

    r = optimize(p, stage, callback=ctrl_c, progress=False)
    assert r.status == "interrupted" and "Ctrl-C" in r.message
    assert r.objective <= r.history[0]["objective"]
    assert np.isfinite(r.params.control_points).all()


@pytest.mark.slow
def test_fig11_scaling_full():
    d = load_design(TABLE1 / "fig11.toml")
    r = optimize(tube_params(d), stages(d)[0], progress=False)
    assert ctubes.max_quad_nonplanarity(r.params.tube().vertices) < 1e-10
    assert r.terms["diameter"] < 1e-5


def test_open_generatrix_orientation_of_its_last_strip():
    # an open zig-zag generatrix (2 strips) along an open arch; turn the last strip's quads to face +z
    p = TubeParams(arch().control_points, False, 41, np.array([[-0.1, 0.0], [0.0, 0.05], [0.1, 0.0]]),
                   closed_generatrix=False)
    quads = list(range(5, 35, 5))
    stage = Stage("o", ["theta", "plane_normals"], max_iterations=40,
                  terms=[Term("orientation", 1.0, {"strip": -1, "quads": quads, "directions": [0.0, 0.0, 1.0]}),
                         Term("normal_smoothness", 0.01), Term("unit_normals")])
    r = optimize(p, stage, progress=False)
    assert r.terms["orientation"] < 0.2 * r.initial_terms["orientation"]
    tube = r.params.tube()
    assert tube.num_strips == 2 and ctubes.max_quad_nonplanarity(tube.vertices, False) < 1e-10
