"""Tube networks with connectors (Fig. 21): gradients, exact developability, exact start joints, the loader,
a small network that closes its joints, and the Fig. 21 design end to end (few iterations)."""

from __future__ import annotations

import copy
import json
import math
import os
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _golden import assert_close
from ctubes.design import DesignError
from ctubes.design.lock import toml_dumps
from ctubes.design.network import fig21_spec, is_network_design, load_network_design
from ctubes.io.mesh import read_obj_groups
from ctubes.network import (
    NetworkProblem,
    initial_state,
    joint_mismatch,
    network_stage,
    network_tubes,
    optimize_network,
)
from ctubes.network.connectors import rotation_matrix, rotation_vector
from ctubes.network.problem import reversed_correspondence, world_polygons
from ctubes.runs.network import run_network, run_network_design

GOLDEN = Path(__file__).parent / "golden" / "network"
UPDATE = os.environ.get("CTUBES_UPDATE_GOLDEN") == "1"

# Two connectors facing each other along x, two arms each tilted in y, tubes crossing over: a small
# network whose end polygons are twisted against the tubes' transport.
SMALL = {
    "design": {"name": "small-network"},
    "network": {
        "graph": "explicit", "unit_mm": 100.0, "K": 5, "M": 13,
        "connector": {"sides": 4, "circumradius": 0.08, "phase_deg": 12.0, "arm_length": 0.15},
        "explicit": {
            "positions": [[0.0, 0.0, 0.0], [1.2, 0.1, 0.05]],
            "rotations": [[0.0, 0.0, 0.0], [0.0, 0.0, math.pi]],
            "arms": [[1.0, 0.45, 0.1], [1.0, -0.45, -0.1]],
            "ups": [[0.0, 0.5, 1.0], [-0.5, 0.0, 1.0]],
            "tubes": [[0, 0, 1, 1], [0, 1, 1, 0]],
        },
        "stages": [
            {"name": "mtube", "variables": ["control_points", "positions"], "max_iterations": 300,
             "weights": {"target_fit": 1.0, "end_match": 100.0, "arm_tangency": 1.0}},
            {"name": "ctube", "variables": ["control_points", "plane_normals", "positions", "rotations"],
             "max_iterations": 100,
             "weights": {"target_fit": 1.0, "end_match": 100.0, "normal_smoothness": 0.001, "arm_tangency": 1.0}},
        ],
        "fabrication": {"enabled": False},
    },
}


@pytest.fixture(scope="module")
def small():
    return load_network_design(SMALL)


@pytest.fixture(scope="module")
def fig21():
    return fig21_spec()


def _random_state(spec, rng, amount=0.05):
    s = initial_state(spec)
    T, M = spec.num_tubes, spec.M
    Q = s.control_points + amount * rng.normal(size=s.control_points.shape)
    P = np.asarray([t.plane_normals for t in network_tubes(spec, s)]) + amount * rng.normal(size=(T, M, 3))
    return s.__class__(Q, P, s.positions + amount * rng.normal(size=s.positions.shape),
                       amount * rng.normal(size=s.rotation_vectors.shape), s.targets, s.shifts)


def _geometry(spec, s):
    from ctubes.network.problem import _end_cross_sections

    return _end_cross_sections(spec, s.control_points, s.plane_normals, s.positions, s.rotation_vectors)


def test_gradient_matches_central_differences(small):
    rng = np.random.default_rng(3)
    spec = replace(small, l_min=1.0)  # eq. (8) active on the inner side of the bends
    state = _random_state(spec, rng)
    stage = network_stage("all", ["control_points", "plane_normals", "positions", "rotations"],
                          {"gluing_edges": 1.0, "normal_smoothness": 0.1, "arm_tangency": 1.0})
    pb = NetworkProblem(spec, stage, state)
    x = pb.x0
    f, g, values = pb.value_and_grad(x)
    assert np.all(values[:4] > 0)  # target, end match, gluing and smoothness all contribute
    h = 1e-5
    for _ in range(4):
        v = rng.normal(size=x.size)
        v /= np.linalg.norm(v)
        fd = (pb.value_and_grad(x + h * v)[0] - pb.value_and_grad(x - h * v)[0]) / (2 * h)
        assert abs(fd - g @ v) <= 1e-6 * max(abs(fd), np.linalg.norm(g)), (fd, g @ v)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), amount=st.floats(0.0, 0.08))
def test_random_states_are_exactly_developable_and_start_on_the_arms(small, seed, amount):
    state = _random_state(small, np.random.default_rng(seed), amount)
    tubes = network_tubes(small, state)
    near = world_polygons(small, state)[small.tubes[:, 0], small.tubes[:, 1]]
    for t, tube in enumerate(tubes):
        assert tube.metrics()["max_quad_nonplanarity"] <= 1e-10
        assert np.array_equal(tube.vertices[0], near[t])  # the start cross-section is the arm polygon itself
        assert np.allclose(tube.directrix[0], near[t].mean(axis=0))
    starts = [j for j in joint_mismatch(small, state) if j["end"] == "start"]
    assert all(j["mismatch"] == 0.0 for j in starts)


def test_end_cross_section_lies_in_the_far_arm_plane(fig21):
    state = initial_state(fig21)
    tubes = network_tubes(fig21, state)
    far = world_polygons(fig21, state)[fig21.tubes[:, 2], fig21.tubes[:, 3]]
    for t, tube in enumerate(tubes):
        n = np.cross(far[t][1] - far[t][0], far[t][2] - far[t][0])
        n /= np.linalg.norm(n)
        assert np.abs((tube.vertices[-1] - far[t][0]) @ n).max() < 1e-12


def test_reversed_traversal_matches_untwisted_arms():
    # no twist of the end polygons: the M-tubes between the tilted arms meet the far polygons exactly
    # under the reversed correspondence; the forward one would not
    spec = load_network_design({"network": {"connector": {"arm_twist_deg": 0.0}}})
    state = initial_state(spec)
    assert max(j["mismatch_mm"] for j in joint_mismatch(spec, state)) < 1e-6
    _, _, _, V, far, _ = _geometry(spec, state)
    forward = [np.abs(V[t, -1] - np.roll(far[t], -s, axis=0)).max() for t in range(spec.num_tubes) for s in range(4)]
    assert min(forward) > 1e-3
    assert reversed_correspondence(4, 3).tolist() == [3, 2, 1, 0]


def test_rotation_vectors_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        w = rng.normal(size=3)
        w *= rng.uniform(0, 3.0) / np.linalg.norm(w)
        R = rotation_matrix(w)
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(rotation_vector(R), w, atol=1e-9)


def test_small_network_closes_its_joints(small):
    state0 = initial_state(small)
    before = max(j["mismatch_mm"] for j in joint_mismatch(small, state0))
    assert before > 1.0  # the twisted end polygons do not meet the M-tubes
    state = state0
    for stage in small.stages:
        res = optimize_network(small, stage, state, progress=False)
        assert res.status in ("converged", "max_iterations")
        assert res.objective <= res.initial_objective
        state = res.state
    after = max(j["mismatch_mm"] for j in joint_mismatch(small, state))
    assert after < 0.01, (before, after)
    assert all(t.metrics()["max_quad_nonplanarity"] <= 1e-10 for t in network_tubes(small, state))


def test_fig21_design_has_the_papers_sizes(fig21):
    assert (fig21.num_connectors, fig21.num_tubes, fig21.connector.num_arms) == (8, 16, 4)
    assert (fig21.K, fig21.M) == (6, 15)
    assert [s.variables for s in fig21.stages] == [["control_points", "positions"],
                                                  ["control_points", "plane_normals", "positions"]]
    # every arm of every connector carries exactly one tube end
    ends = {tuple(r) for r in fig21.tubes[:, :2].tolist()} | {tuple(r) for r in fig21.tubes[:, 2:].tolist()}
    assert len(ends) == 32


def _quick_summary(result):
    return {"initial_max_mismatch_mm": result["initial_max_mismatch_mm"],
            "stages": [{"stage": s["stage"], "iterations": s["iterations"], "terms": s["terms"]}
                       for s in result["stages"]]}


def test_fig21_runs_end_to_end_quickly(fig21, tmp_path):
    out = tmp_path / "fig21"
    result = run_network(fig21, out, quiet=True, max_iterations=3, render_size=(200, 150))
    assert result["status"] == "max_iterations"  # capped at 3: an honest status, still exit 0
    assert [s["iterations"] for s in result["stages"]] == [3, 3]
    assert result["max_quad_nonplanarity"] < 1e-10
    assert len(result["joints"]) == 32 and result["max_start_mismatch_mm"] == 0.0
    assert result["self_intersections"] == 0
    assert result["max_end_mismatch_mm"] < result["initial_max_mismatch_mm"]
    for name in ("tube.obj", "connectors.obj", "render.png", "render_initial.png", "history.png", "result.json",
                 "strips.svg", "strips.dxf", "strips.pdf"):
        assert (out / name).is_file(), name
    assert not list(out.glob(".*.tmp"))
    report = (out / "report.html").read_text()
    assert re.search(r'<iframe srcdoc="[^"]+" class="view"', report)  # the network in 3D, connectors too
    assert report.count("data:image/png;base64,") == 5  # renders, history, flat strips, assembly map
    on_disk = json.loads((out / "result.json").read_text())
    assert on_disk["max_mismatch_mm"] == result["max_mismatch_mm"]
    _, groups = read_obj_groups(out / "tube.obj")
    assert {f"tube{t:02d}_strip_{s}" for t in range(16) for s in range(4)} <= set(groups)
    assert all(len(groups[f"tube03_strip_{s}"]) == fig21.M - 1 for s in range(4))
    _, cgroups = read_obj_groups(out / "connectors.obj")
    assert sorted(cgroups) == [f"connector{k:02d}" for k in range(8)]
    got = _quick_summary(result)
    path = GOLDEN / "fig21-quick.json"
    if UPDATE or not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(got, indent=2) + "\n")
        if not UPDATE:
            pytest.fail(f"golden file {path} was missing and has been written; check it in")
    assert_close(got, json.loads(path.read_text()), abs_tol=1e-12)


@pytest.mark.parametrize("patch, key", [
    ({"K": 2}, "network.K"),
    ({"connector": {"sides": 2}}, "network.connector.sides"),
    ({"connector": {"colour": "red"}}, "network.connector.colour"),
    ({"graph": "cube"}, "network.graph"),
    ({"stages": [{"name": "a", "variables": ["theta"]}]}, "network.stages[0].variables"),
    ({"stages": [{"name": "a", "variables": ["positions"], "weights": {"closure": 1.0}}]},
     "network.stages[0].weights.closure"),
    ({"graph": "explicit"}, "network.explicit"),
    ({"fabrication": {"sheet_width": -1.0}}, "network.fabrication"),
])
def test_loader_names_the_bad_key(patch, key):
    with pytest.raises(DesignError) as exc:
        load_network_design({"network": patch})
    assert any(p == key for p, _ in exc.value.problems), exc.value.problems
    assert key in str(exc.value)


def test_explicit_tubes_are_checked():
    bad = json.loads(json.dumps(SMALL))
    bad["network"]["explicit"]["tubes"] = [[0, 0, 1, 1], [0, 0, 1, 0]]
    with pytest.raises(DesignError, match="more than one tube end"):
        load_network_design(bad)


def test_design_file_loads(tmp_path):
    from ctubes.design.network import FIG21_PATH

    spec = load_network_design(FIG21_PATH)
    assert spec.name == "fig21-network" and spec.figure == "21" and spec.unit_mm == 250.0
    assert load_network_design("fig21-network").tubes.tolist() == spec.tubes.tolist()  # by gallery name
    assert is_network_design(FIG21_PATH) and is_network_design("fig21-network")
    assert not is_network_design(tmp_path / "missing.toml") and not is_network_design({"design": {}})
    broken = tmp_path / "broken.toml"
    broken.write_text("[network\n")
    with pytest.raises(DesignError, match="not valid TOML"):
        load_network_design(broken)


@pytest.mark.slow
def test_fig21_full_run(fig21, tmp_path):
    result = run_network(fig21, tmp_path / "fig21", quiet=True)
    assert result["status"] in ("ok", "max_iterations")  # the paper's stage 2 also stops at its 5000 cap
    assert result["max_quad_nonplanarity"] < 1e-10
    assert result["max_mismatch_mm"] < 0.05
    assert result["stages"][0]["max_mismatch_mm"] < 0.05
    assert result["self_intersections"] == 0


def test_run_network_design_applies_overrides_and_returns_an_outcome(tmp_path):
    outcome = run_network_design(SMALL, tmp_path / "small", quiet=True, render_size=(120, 90),
                                 overrides=["network.stages.0.max_iterations=2", "network.stages.1.max_iterations=1"])
    assert outcome.exit_code == 0 and outcome.status == "max_iterations"
    assert [s["iterations"] for s in outcome.result["stages"]] == [2, 1]
    assert [s["name"] for s in outcome.result["stages"]] == ["mtube", "ctube"]
    assert outcome.result["strips"] == 8 and outcome.result["fabrication"] is None
    assert (tmp_path / "small" / "result.json").is_file() and not (tmp_path / "small" / "strips.svg").exists()
    with pytest.raises(DesignError, match="network.K"):
        run_network_design(SMALL, tmp_path / "bad", overrides=["network.K=1"])


def test_connector_meshes_end_in_the_tubes_cross_sections(fig21):
    from ctubes.runs.network import connector_meshes

    rng = np.random.default_rng(5)
    state = _random_state(fig21, rng, 0.05)
    polys = world_polygons(fig21, state)
    tubes = network_tubes(fig21, state)
    A, N = fig21.connector.num_arms, fig21.connector.N
    for c, (pts, tris) in enumerate(connector_meshes(fig21, state)):
        assert tris.min() >= 0 and tris.max() < len(pts)
        ends = pts[A * N:].reshape(A, N, 3)
        assert np.allclose(ends, polys[c], atol=1e-12)
    for t, tube in enumerate(tubes):  # each tube starts on the mesh of its start connector's arm
        c0, a0 = fig21.tubes[t, :2]
        assert np.allclose(tube.vertices[0], polys[c0, a0], atol=1e-12)


def test_lock_file_holds_the_state_exactly_and_export_rebuilds_the_run(tmp_path):
    from ctubes.network.problem import NetworkState
    from ctubes.runs.pipeline import export_result

    out = tmp_path / "run"
    result = run_network_design(SMALL, out, quiet=True, render_size=(120, 90),
                                overrides=["network.stages.0.max_iterations=3", "network.stages.1.max_iterations=2"]
                                ).result
    lock = out / "design.lock.toml"
    assert result["files"]["lock"] == "design.lock.toml" and (out / "report.html").is_file()
    spec = load_network_design(lock)
    assert spec.state is not None
    saved, reached = NetworkState.from_dict(spec.state), NetworkState.from_dict(result["state"])
    for name in ("control_points", "positions", "rotation_vectors", "targets", "shifts"):
        assert np.array_equal(getattr(saved, name), getattr(reached, name)), name  # floats written exactly
    again = export_result(out, tmp_path / "export", overrides=["network.fabrication.enabled=true"], quiet=True)
    assert again.exit_code == 0 and again.result["stages"] == result["stages"]
    assert again.result["max_mismatch_mm"] == result["max_mismatch_mm"]
    assert (tmp_path / "export" / "tube.obj").read_text() == (out / "tube.obj").read_text()
    assert again.result["fabrication"]["strips"] == 8 and (tmp_path / "export" / "strips.svg").is_file()
    with pytest.raises(DesignError, match=r"network.state.positions: expected finite numbers of shape \(2, 3\)"):
        load_network_design({**SMALL, "network": {**SMALL["network"], "state": {**spec.state, "positions": [[0.0]]}}})


def test_an_interrupted_network_run_resumes_at_the_interrupted_stage(tmp_path, monkeypatch):
    import ctubes.runs.network as network_run

    overrides = ["network.stages.0.max_iterations=4", "network.stages.1.max_iterations=6"]
    real = network_run.optimize_network

    def interrupt_second_stage(spec, stage, state, **kw):
        if stage.name == "ctube":
            kw["callback"] = lambda k, state, info: k >= 2  # as Ctrl-C does: stop, keep the best state
        return real(spec, stage, state, **kw)

    out = tmp_path / "run"
    monkeypatch.setattr(network_run, "optimize_network", interrupt_second_stage)
    first = run_network_design(SMALL, out, quiet=True, render_size=(120, 90), overrides=overrides)
    assert first.exit_code == 130 and first.status == "interrupted"
    progress = json.loads((out / "progress.json").read_text())
    assert [s["name"] for s in progress["stages"]] == ["mtube"] and (out / "design.lock.toml").is_file()
    ckpt = json.loads((out / "checkpoint" / "stage-2.json").read_text())  # networks checkpoint like single tubes
    assert ckpt["iteration"] == 2 and "result" not in ckpt and ckpt["stage"]["kind"] == "network"
    monkeypatch.setattr(network_run, "optimize_network", real)
    second = run_network_design(SMALL, out, quiet=True, render_size=(120, 90), overrides=overrides, resume=True)
    assert second.exit_code == 0 and [s["name"] for s in second.result["stages"]] == ["mtube", "ctube"]
    assert second.result["stages"][0] == first.result["stages"][0]  # not run again
    assert second.result["stages"][1]["iterations"] == 6  # the checkpoint's 2 iterations, then 4 more
    assert not (out / "checkpoint").exists()
    fresh = run_network_design(SMALL, tmp_path / "fresh", quiet=True, render_size=(120, 90), overrides=overrides)
    assert second.result["max_mismatch_mm"] <= fresh.result["stages"][0]["max_mismatch_mm"]


def test_network_stages_are_optimize_stages_of_the_network_kind():
    from ctubes.errors import InvalidInputError
    from ctubes.optimize import Stage
    from ctubes.optimize.solver import OptimizeResult

    stage = network_stage("s", ["positions", "plane_normals"], {"end_match": 5.0})
    assert isinstance(stage, Stage) and stage.kind == "network"
    assert stage.weights() == {"target_fit": 1.0, "end_match": 5.0, "gluing_edges": 1.0, "normal_smoothness": 0.01}
    assert Stage.from_dict(stage.to_dict()) == stage
    with pytest.raises(InvalidInputError, match="unknown variable"):
        network_stage("s", ["theta"])
    with pytest.raises(InvalidInputError, match="unknown network term"):
        Stage("s", ["positions"], terms=[{"name": "closure"}], kind="network")
    with pytest.raises(InvalidInputError, match="unknown term"):
        Stage("s", ["control_points"], terms=[{"name": "arm_tangency"}])  # a tube stage knows no network term
    assert OptimizeResult.__name__ == "OptimizeResult"  # one result type: optimize_network returns it too


def test_a_network_too_small_to_cut_is_refused_not_noted(tmp_path):
    """Issue 16: requested strip files that are not written fail the run (too_small, exit 3), networks too."""
    tiny = copy.deepcopy(SMALL)
    tiny["network"]["unit_mm"] = 1.0  # strips 0.1 mm wide
    tiny["network"]["fabrication"] = {"enabled": True}
    path = tmp_path / "tiny.toml"
    path.write_text(toml_dumps(tiny))
    outcome = run_network_design(path, tmp_path / "tiny", quiet=True, render_size=(80, 60),
                                 overrides=["network.stages.0.max_iterations=1", "network.stages.1.max_iterations=1"])
    assert outcome.status == "too_small" and outcome.exit_code == 3
    assert "narrowest strip" in outcome.message or any("narrowest strip" in n for n in outcome.result["notes"])
    assert not list((tmp_path / "tiny").glob("strips*"))
