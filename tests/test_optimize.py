"""TubeParams, Symmetry, Stage, the solver (history, callback, checkpoints, NaN back-off) and Fig. 9 (1)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ctubes
from ctubes import regular_polygon
from ctubes.core.metrics import closure_report
from ctubes.core.spline import sampling_matrix
from ctubes.core.torus_knot import closing_minor_radius
from ctubes.optimize import Problem, Stage, Symmetry, Term, TubeParams, optimize, run_stages
from ctubes.optimize.symmetry import apex_expansion, control_point_expansion, normal_expansion

GOLDEN = Path(__file__).parent / "golden" / "optimize"
TABLE1 = Path(__file__).resolve().parent.parent / "benchmarks" / "table1.py"


def table1_problem(name: str):
    """Initial params and first stage of a Table 1 row, read from ``benchmarks/table1/<name>.toml`` as the benchmark
    reads it."""
    import importlib.util
    import sys

    from ctubes.design import stages, tube_params

    spec = importlib.util.spec_from_file_location("ctubes_bench_table1", TABLE1)
    table1 = sys.modules.setdefault(spec.name, importlib.util.module_from_spec(spec))
    spec.loader.exec_module(table1)
    design = table1.make_row(name, None).design
    return tube_params(design), stages(design)[0]


def trefoil(**kw) -> TubeParams:
    return TubeParams.from_curve("trefoil", 18, 199, regular_polygon(3, 0.3), **kw)


# -- TubeParams -------------------------------------------------------------------------------------------------

def test_params_round_trip_is_exact_through_json():
    rng = np.random.default_rng(3)
    p = trefoil(plane_normals=rng.normal(size=(199, 3)), apex=1 + rng.normal(size=199) / 3, theta=0.1 + 1e-17,
                scale=np.pi)
    q = TubeParams.from_dict(json.loads(json.dumps(p.to_dict())))
    assert q == p
    assert np.array_equal(q.plane_normals, p.plane_normals) and q.scale == p.scale


def test_params_validation_names_the_field():
    with pytest.raises(ctubes.InvalidInputError, match="plane_normals"):
        trefoil(plane_normals=np.ones((10, 3)))
    with pytest.raises(ctubes.InvalidInputError, match="apex"):
        trefoil(apex=np.ones(3))
    with pytest.raises(ctubes.InvalidInputError, match="M"):
        TubeParams(np.zeros((4, 3)), False, 1, regular_polygon(3))
    with pytest.raises(ctubes.InvalidInputError, match="unknown key"):
        TubeParams.from_dict({**trefoil().to_dict(), "colour": 1})


def test_params_tube_is_the_m_tube():
    p = trefoil()
    tube = p.tube()
    assert tube.vertices.shape == (199, 3, 3)
    assert np.degrees(ctubes.defect_angle(tube.directrix)) == pytest.approx(232.6, abs=0.05)


# -- Symmetry ---------------------------------------------------------------------------------------------------

@settings(max_examples=20, deadline=None)
@given(st.integers(2, 5), st.integers(2, 4), st.integers(0, 2**32 - 1))
def test_rotation_expansion_gives_a_symmetric_directrix(order, per_piece, seed):
    rng = np.random.default_rng(seed)
    sym = Symmetry("rotation", order=order, axis=tuple(rng.normal(size=3)), center=tuple(rng.normal(size=3)))
    K, Mp = order * per_piece, 5
    M = order * Mp + 1
    e = control_point_expansion(sym, K, closed=True)
    assert e.base_size == per_piece
    Q = e.apply_numpy(rng.normal(size=(per_piece, 3)))
    X = sampling_matrix(K, M, True) @ Q
    for j in range(M - Mp):
        np.testing.assert_allclose(sym.transform_points(X[j]), X[j + Mp], atol=1e-12)
    en = normal_expansion(sym, M, True)
    P = en.apply_numpy(rng.normal(size=(Mp, 3)))
    np.testing.assert_allclose(P[Mp:2 * Mp], P[:Mp] @ sym.rotation_matrix(1).T, atol=1e-12)
    np.testing.assert_array_equal(P[-1], P[0])
    ea = apex_expansion(sym, M, True)
    a = ea.apply_numpy(rng.normal(size=Mp))
    np.testing.assert_array_equal(a[1:Mp + 1], a[Mp + 1:2 * Mp + 1])


@settings(max_examples=20, deadline=None)
@given(st.integers(4, 9), st.booleans(), st.integers(0, 2**32 - 1))
def test_mirror_expansion_gives_a_mirrored_directrix(K, closed, seed):
    rng = np.random.default_rng(seed)
    if closed:
        K += K % 2
    n = rng.normal(size=3)
    sym = Symmetry("mirror", plane_normal=tuple(n), center=tuple(rng.normal(size=3)))
    e = control_point_expansion(sym, K, closed)
    Q = e.apply_numpy(rng.normal(size=(e.base_size, 3)))
    M = 21
    X = sampling_matrix(K, M, closed) @ Q
    np.testing.assert_allclose(sym.transform_points(X), X[::-1], atol=1e-10)
    a = apex_expansion(sym, M, closed).apply_numpy(1 + rng.random(M // 2))
    np.testing.assert_allclose(a[1:] * a[1:][::-1], 1.0)


def test_symmetry_shrinks_the_variables_and_finds_the_rotation_sense():
    p = trefoil()
    free = Problem(p, Stage("a", ["control_points"], terms=[Term("closure")]))
    sym = Problem(p, Stage("b", ["control_points"], terms=[Term("closure")],
                            symmetry=Symmetry("rotation", 3, axis=(0, 0, -1))))
    assert free.x0.size == 54 and sym.x0.size == 18
    assert sym.symmetry.axis == (0.0, 0.0, 1.0)  # the trefoil turns counter-clockwise about +z
    Q = sym.params_from(sym.x0).control_points
    np.testing.assert_allclose(Q, p.control_points, atol=1e-12)
    bent = p.replace(control_points=p.control_points + np.r_[[[0.0, 0.0, 0.1]], np.zeros((17, 3))])
    with pytest.raises(ctubes.InvalidInputError, match="not rotation-symmetric"):
        Problem(bent, Stage("d", ["plane_normals"], terms=[Term("closure")], symmetry=Symmetry("rotation", 3)))
    with pytest.raises(ctubes.InvalidInputError, match="divisible"):
        Problem(p, Stage("c", ["control_points"], terms=[Term("closure")], symmetry=Symmetry("rotation", 4)))


def test_freeze_keeps_entries():
    p = trefoil()
    prob = Problem(p, Stage("f", ["control_points", "theta"], freeze={"control_points": [0, -1]},
                            terms=[Term("closure")]))
    assert prob.x0.size == 16 * 3 + 1
    r = optimize(p, Stage("f", ["control_points"], freeze={"control_points": [0, -1]},
                          terms=[Term("target_fit"), Term("closure", 100.0)], max_iterations=3), progress=False)
    np.testing.assert_array_equal(r.params.control_points[[0, -1]], p.control_points[[0, -1]])
    assert not np.array_equal(r.params.control_points[1], p.control_points[1])
    # a single entry: the z coordinate of control point 3
    r = optimize(p, Stage("f", ["control_points"], freeze={"control_points": [[3, 2]]},
                          terms=[Term("target_fit"), Term("closure", 100.0)], max_iterations=3), progress=False)
    assert r.params.control_points[3, 2] == p.control_points[3, 2]
    assert not np.array_equal(r.params.control_points[3, :2], p.control_points[3, :2])
    with pytest.raises(ctubes.InvalidInputError, match="out of range"):
        Problem(p, Stage("f", ["control_points"], freeze={"control_points": [[3, 5]]}, terms=[Term("closure")]))


def test_stage_round_trip_and_validation():
    s = Stage("s", ["plane_normals", "apex"], freeze={"apex": [0]}, terms=[Term("diameter", 2.0, {"target": 0.5})],
              symmetry=Symmetry("rotation", 3), max_iterations=7)
    assert Stage.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    with pytest.raises(ctubes.InvalidInputError, match="unknown variable"):
        Stage("s", ["normals"])


# -- solver -----------------------------------------------------------------------------------------------------

def test_fig9_design_1_closes_at_240_degrees():
    params, stage = table1_problem("fig9-1")
    r = optimize(params, stage, progress=False)
    golden = json.loads((GOLDEN / "fig9-1.json").read_text())
    tube = r.params.tube()
    report = closure_report(tube.vertices)
    assert r.status == "converged"
    assert np.degrees(ctubes.defect_angle(tube.directrix)) == pytest.approx(240.0, abs=0.1)
    assert report["closure_error"] <= 1e-4 and report["best_shift"] == 2
    assert r.objective == pytest.approx(golden["objective"], rel=1e-3)
    assert abs(r.iterations - golden["iterations"]) <= 5
    assert len(r.history) == r.iterations
    assert [h["iteration"] for h in r.history] == list(range(1, r.iterations + 1))
    assert set(r.history[-1]["terms"]) == {"target_fit", "closure", "gluing_edges"}
    assert r.history[-1]["objective"] < r.history[0]["objective"] < r.initial_objective
    assert r.initial_terms["closure"] > 1e3 * r.terms["closure"]
    assert r.compile_s > 0 and r.time_s >= r.compile_s and r.evaluations > r.iterations
    assert ctubes.max_quad_nonplanarity(tube.vertices) < 1e-10


def _quick_stage(n=20):
    return Stage("quick", ["control_points"], terms=[Term("target_fit"), Term("closure", 100.0)],
                 symmetry=Symmetry("rotation", 3), max_iterations=n)


def test_callback_stops_and_sees_params():
    seen = []

    def cb(k, params, info):
        seen.append((k, info["objective"], isinstance(params, TubeParams)))
        return k >= 3

    r = optimize(trefoil(), _quick_stage(), callback=cb, progress=False)
    assert r.status == "interrupted" and r.iterations == 3
    assert [s[0] for s in seen] == [1, 2, 3] and all(s[2] for s in seen)


def test_checkpoint_and_resume(tmp_path):
    path = tmp_path / "ck.json"
    stage = _quick_stage(12)
    first = optimize(trefoil(), stage, callback=lambda k, p, i: k >= 4, progress=False, checkpoint_path=path,
                     checkpoint_every=0.0)
    assert first.status == "interrupted"
    data = json.loads(path.read_text())
    assert data["iteration"] == 4 and "result" not in data
    resumed = optimize(trefoil(), stage, progress=False, checkpoint_path=path, resume=True)
    assert resumed.iterations > 4
    assert [h["iteration"] for h in resumed.history][:4] == [1, 2, 3, 4]
    again = optimize(trefoil(), stage, progress=False, checkpoint_path=path, resume=True)
    assert again.iterations == resumed.iterations and again.objective == resumed.objective
    with pytest.raises(ctubes.InvalidInputError, match="different stage"):
        optimize(trefoil(), _quick_stage(13), progress=False, checkpoint_path=path, resume=True)
    with pytest.raises(ctubes.InvalidInputError, match="other parameters"):
        optimize(trefoil(theta=0.5), stage, progress=False, checkpoint_path=path, resume=True)


def test_run_stages_resumes_stage_by_stage(tmp_path):
    stages = [_quick_stage(3), Stage("normals", ["plane_normals"], terms=[Term("closure", 100.0)], max_iterations=2)]
    path = tmp_path / "run.json"
    first = run_stages(trefoil(), stages, progress=False, checkpoint_path=path)
    assert (tmp_path / "run-0.json").exists() and (tmp_path / "run-1.json").exists()
    again = run_stages(trefoil(), stages, progress=False, checkpoint_path=path, resume=True)
    assert [r.objective for r in again] == [r.objective for r in first]
    assert again[1].params == first[1].params


def test_nonfinite_evaluation_is_backed_off(monkeypatch):
    calls = {"n": 0}
    original = Problem.value_and_grad

    def flaky(self, x):
        calls["n"] += 1
        f, g, v = original(self, x)
        if calls["n"] == 3:
            return float("nan"), g * np.nan, v
        return f, g, v

    monkeypatch.setattr(Problem, "value_and_grad", flaky)
    r = optimize(trefoil(), _quick_stage(10), progress=False)
    assert r.nonfinite_evaluations == 1 and "non-finite" in r.message
    assert np.isfinite(r.objective) and np.isfinite(r.params.control_points).all()


def test_progress_line(capsys):
    optimize(trefoil(), _quick_stage(2), progress=True)
    err = capsys.readouterr().err
    assert "[quick] it" in err and "|g|" in err


def test_run_stages_chains_results():
    p = trefoil()
    stages = [_quick_stage(3), Stage("normals", ["plane_normals"], terms=[Term("closure", 100.0),
                                                                        Term("unit_normals")], max_iterations=3)]
    r1, r2 = run_stages(p, stages, progress=False)
    assert r2.params.plane_normals is not None
    np.testing.assert_array_equal(r2.params.control_points, r1.params.control_points)


def test_m_tube_closing_radius_by_bisection():
    r, steps = closing_minor_radius(tol=1e-4)
    assert r == pytest.approx(0.2054, abs=1e-3) and steps > 3


def _abnormal_minimize(monkeypatch):
    """Make scipy's L-BFGS-B end with an abnormal line search after its real iterations."""
    import ctubes.optimize.solver as solver

    real = solver.minimize

    def fake(*args, **kwargs):
        res = real(*args, **kwargs)
        res.status, res.message, res.success = 2, "ABNORMAL_TERMINATION_IN_LNSRCH", False
        return res

    monkeypatch.setattr(solver, "minimize", fake)


def test_abnormal_line_search_with_a_large_gradient_is_stalled(monkeypatch):
    _abnormal_minimize(monkeypatch)
    r = optimize(trefoil(), _quick_stage(4), progress=False)
    assert r.status == "stalled" and "stalled" in r.message and "max|g|" in r.message
    assert np.isfinite(r.objective) and r.objective < r.initial_objective


def test_abnormal_line_search_at_a_small_relative_gradient_is_converged(monkeypatch):
    _abnormal_minimize(monkeypatch)
    stage = Stage("quick", ["control_points"], terms=[Term("target_fit"), Term("closure", 100.0)],
                  symmetry=Symmetry("rotation", 3), max_iterations=4, gtol=1e3)
    r = optimize(trefoil(), stage, progress=False)
    assert r.status == "converged" and "projected gradient" in r.message


def test_abnormal_status_rule_is_relative_to_the_objective():
    from ctubes.optimize.solver import abnormal_status

    g = np.array([0.0, -3e-3, 1e-3])
    assert abnormal_status(100.0, g, 1e-4)[0] == "converged"  # 3e-3 <= 1e-4 * 100
    assert abnormal_status(10.0, g, 1e-4)[0] == "stalled"
    assert abnormal_status(0.01, np.array([5e-5]), 1e-4)[0] == "converged"  # floor of 1 on |J|
    assert abnormal_status(1.0, np.array([np.inf]), 1e-4)[0] == "failed"
