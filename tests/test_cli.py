"""The ``ctubes`` command end to end: real files, exit codes, JSON summaries, export, resume, determinism."""

from __future__ import annotations

import html as html_module
import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import ctubes
from ctubes.cli import main
from ctubes.design import gallery, load_design
from ctubes.runs import pipeline as run_module
from ctubes.runs.outcome import TIMING_KEYS

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
REQUIRED_KEYS = {"design", "stages", "objective", "closure_error", "defect_angle_deg", "max_quad_nonplanarity",
                 "min_gluing_edge_length", "strips", "segments", "sheets", "files"}
SMALL = """
[design]
name = "small"
[directrix]
curve = "torus_knot"
params = {p = 2, q = 3}
K = 12
M = 61
[generatrix]
sides = 3
circumradius = 0.15
[[stages]]
name = "first"
variables = ["control_points"]
max_iterations = 3
[[stages.terms]]
name = "target_fit"
[[stages.terms]]
name = "closure"
weight = 10.0
[[stages]]
name = "second"
variables = ["plane_normals"]
max_iterations = 3
[[stages.terms]]
name = "closure_exact"
[[stages.terms]]
name = "normal_smoothness"
[fabrication]
enabled = false
"""


def ctubes_cmd(*args, cwd):
    return subprocess.run([sys.executable, "-m", "ctubes", *args], cwd=cwd, env=ENV, capture_output=True,
                          text=True, timeout=300)


def without_timings(result: dict) -> dict:
    def strip(v):
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if k not in TIMING_KEYS}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v
    return strip(result)


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert ctubes.__version__ in capsys.readouterr().out


@pytest.mark.sparrow  # the default run as a user gets it
def test_default_run_end_to_end(tmp_path):
    """`ctubes run` with no argument: the trefoil lamp into ./ctubes-out/trefoil-lamp/."""
    proc = ctubes_cmd("run", "--max-iterations", "3", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["status"] == "max_iterations" and summary["design"] == "trefoil-lamp"
    out = tmp_path / "ctubes-out" / "trefoil-lamp"
    result = json.loads((out / "result.json").read_text())
    assert REQUIRED_KEYS <= set(result)
    (stage,) = result["stages"]
    assert {"variables", "terms", "iterations", "evaluations", "time_s", "status"} <= set(stage)
    assert stage["variables"] == ["control_points"] and stage["iterations"] <= 3
    assert result["max_quad_nonplanarity"] < 1e-10
    for name in ("tube.obj", "render.png", "history.png", "result.json", "design.lock.toml", "report.html"):
        assert (out / name).is_file(), name
        assert result["files"][Path(name).stem if name != "design.lock.toml" else "lock"] == name
    for name in ("strips_flat.obj", "strips.svg", "strips.dxf", "strips.pdf", "supports.obj", "strips.png"):
        assert (out / name).is_file(), name
        assert name in result["files"].values()
    assert result["defect_angle_deg"] == pytest.approx(240.0, abs=1.0)
    assert result["segments"] >= 7 and result["sheets"] >= 1
    assert not (out / "checkpoint").exists() and not (out / "progress.json").exists()
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and 'href="tube.obj"' in html
    view = html_module.unescape(re.search(r'<iframe srcdoc="([^"]*)" class="view"', html).group(1))
    data = json.loads(re.search(r'id="ctubes-data">(.*?)</script>', view, re.S).group(1))
    assert (data["M"], data["N"]) == (result["M"], result["N"])  # the optimized tube, in 3D, inside the report
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporaries


def test_run_writes_strip_groups_and_lock_rebuilds_tube(tmp_path):
    from ctubes.design import tube_params
    from ctubes.io.mesh import read_obj_groups

    design = tmp_path / "small.toml"
    design.write_text(SMALL)
    assert main(["run", str(design), "--out", str(tmp_path / "r"), "--quiet"]) == 0
    pts, groups = read_obj_groups(tmp_path / "r" / "tube.obj")
    assert [g for g in groups if g.startswith("strip_")] == ["strip_0", "strip_1", "strip_2"]
    result = json.loads((tmp_path / "r" / "result.json").read_text())
    assert [s["name"] for s in result["stages"]] == ["first", "second"]
    locked = load_design(tmp_path / "r" / "design.lock.toml")
    tube = tube_params(locked).tube()
    n = tube.M * tube.N
    np.testing.assert_allclose(pts[:n].reshape(tube.M, tube.N, 3), tube.vertices, atol=1e-11)
    assert "state" in tomllib.loads((tmp_path / "r" / "design.lock.toml").read_text())


def test_two_runs_identical(tmp_path):
    design = tmp_path / "small.toml"
    design.write_text(SMALL)
    for name in ("a", "b"):
        assert main(["run", str(design), "--out", str(tmp_path / name), "--quiet"]) == 0
    a, b = tmp_path / "a", tmp_path / "b"
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    for name in names:
        if name in ("result.json", "report.html"):
            continue
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    ra, rb = (json.loads((d / "result.json").read_text()) for d in (a, b))
    assert without_timings(ra) == without_timings(rb)


def test_check_prints_plan(tmp_path, capsys):
    assert main(["check"]) == 0
    out = capsys.readouterr().out
    assert "valid design 'trefoil-lamp'" in out and "stage 1" in out and "defect angle 232.5" in out
    assert main(["check", "trefoil-lamp", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["valid"] and info["K"] == 18 and info["M"] == 199 and info["symmetry"] == "rotation order 3"


def test_bad_design_exit_2_names_file_key_and_expectation(tmp_path, capsys, monkeypatch):
    bad = tmp_path / "bad.toml"
    bad.write_text(SMALL.replace("circumradius = 0.15", "circumradius = 0.15\ncircumradis = 2"))
    proc = ctubes_cmd("check", str(bad), cwd=tmp_path)
    assert proc.returncode == 2
    assert f"{bad}: generatrix.circumradis: unknown key (did you mean 'circumradius'?)" in proc.stderr
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(bad), "--json"]) == 2
    assert json.loads(capsys.readouterr().out)["status"] == "bad_input"
    assert not (tmp_path / "ctubes-out").exists()  # nothing is started on bad input


def test_missing_design_file_and_curve_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml")]) == 2
    assert "no such design file" in capsys.readouterr().err
    d = tmp_path / "c.toml"
    d.write_text(SMALL.replace('curve = "torus_knot"\nparams = {p = 2, q = 3}', 'file = "curve.csv"\nclosed = true'))
    assert main(["check", str(d)]) == 2
    err = capsys.readouterr().err
    assert "directrix.file" in err and "curve.csv" in err and "does not exist" in err


def test_curve_file_relative_to_design(tmp_path, capsys):
    sub = tmp_path / "designs"
    sub.mkdir()
    s = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    np.savetxt(sub / "curve.csv", np.c_[2 * np.cos(s), np.sin(s), 0.3 * np.sin(2 * s)], delimiter=",")
    d = sub / "c.toml"
    d.write_text(SMALL.replace('curve = "torus_knot"\nparams = {p = 2, q = 3}', 'file = "curve.csv"\nclosed = true'))
    assert main(["check", str(d), "--quiet"]) == 0


def test_degenerate_construction_is_bad_input(tmp_path, capsys):
    d = tmp_path / "deg.toml"
    d.write_text(SMALL.replace('curve = "torus_knot"\nparams = {p = 2, q = 3}',
                               'points = [[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]]').replace("K = 12", "K = 4"))
    assert main(["run", str(d), "--out", str(tmp_path / "o")]) == 2
    assert "at directrix index j=" in capsys.readouterr().err


def test_examples_list_and_write(tmp_path, capsys):
    assert main(["examples"]) == 0
    out = capsys.readouterr().out
    for name in gallery.names():
        assert name in out
    assert "trefoil-lamp" in out.splitlines()[0] and "(default)" in out.splitlines()[0]
    target = tmp_path / "mine.toml"
    assert main(["examples", "fig9-2-integer-closure", "--write", str(target)]) == 0
    assert target.read_text() == gallery.text("fig9-2-integer-closure")
    assert load_design(target).doc["directrix"]["curve"] == "trefoil"
    assert main(["examples", "fig9-2-integer-closre"]) == 2
    assert "did you mean 'fig9-2-integer-closure'" in capsys.readouterr().err


def _fake_optimizer(real, fail_at=None, interrupt_at=None, calls=None):
    def optimize(params, stage, **kw):
        n = len(calls)
        calls.append(stage.name)
        res = real(params, stage, **kw)
        if n == interrupt_at:
            res.status = "interrupted"
        if n == fail_at:
            res.status, res.message = "failed", "objective is NaN"
        return res
    return optimize


def _small_design_with_fake_optimizer(tmp_path, monkeypatch, **when):
    """The small design written out, and `ctubes run` optimizing through :func:`_fake_optimizer` (``when``: its
    interrupt_at / fail_at); returns the design file, the run folder and the list of stages it was called for."""
    from ctubes.optimize import optimize as real

    design = tmp_path / "small.toml"
    design.write_text(SMALL)
    calls: list[str] = []
    monkeypatch.setattr(run_module, "_optimizer", lambda: _fake_optimizer(real, calls=calls, **when))
    return design, tmp_path / "r", calls


def test_a_broken_stage_checkpoint_is_bad_input_naming_it(tmp_path, monkeypatch, capsys):
    design, out, calls = _small_design_with_fake_optimizer(tmp_path, monkeypatch, interrupt_at=1)
    assert main(["run", str(design), "--out", str(out), "--quiet"]) == 130
    ckpt = out / "checkpoint" / "stage-2.json"
    ckpt.parent.mkdir(exist_ok=True)
    ckpt.write_text("{half a checkpoint")
    capsys.readouterr()
    assert main(["run", str(design), "--out", str(out), "--quiet", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "stage-2.json" in err and "delete it to run stage 2 again" in err


def test_interrupt_then_resume(tmp_path, monkeypatch):
    design, out, calls = _small_design_with_fake_optimizer(tmp_path, monkeypatch, interrupt_at=1)
    assert main(["run", str(design), "--out", str(out), "--quiet"]) == 130
    progress = json.loads((out / "progress.json").read_text())
    assert [s["name"] for s in progress["stages"]] == ["first"]
    assert (out / "design.lock.toml").is_file() and not (out / "result.json").exists()
    _, _, calls = _small_design_with_fake_optimizer(tmp_path, monkeypatch)  # no interruption now, same design
    assert main(["run", str(design), "--out", str(out), "--quiet", "--resume"]) == 0
    assert calls == ["second"]  # the finished stage is not run again
    result = json.loads((out / "result.json").read_text())
    assert [s["name"] for s in result["stages"]] == ["first", "second"]


def test_failed_optimization_exit_3_keeps_last_good_state(tmp_path, monkeypatch, capsys):
    design, out, calls = _small_design_with_fake_optimizer(tmp_path, monkeypatch, fail_at=1)
    assert main(["run", str(design), "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert "objective is NaN" in err and "design.lock.toml" in err
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "failed"
    locked = load_design(out / "design.lock.toml")
    assert locked.doc["state"]["control_points"] == result["params"]["control_points"]


def test_export_reuses_result_without_optimizing(tmp_path, monkeypatch, capsys):
    design = tmp_path / "small.toml"
    design.write_text(SMALL)
    out = tmp_path / "r"
    assert main(["run", str(design), "--out", str(out), "--quiet"]) == 0
    before = json.loads((out / "result.json").read_text())
    monkeypatch.setattr(run_module, "_optimizer", lambda: pytest.fail("export must not optimize"))
    again = tmp_path / "e"
    assert main(["export", str(out / "result.json"), "--out", str(again), "--set", "units.length=\"in\"",
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    # the same tube: its status is the run's (3 iterations leave SMALL's seam overlapping: self_intersecting)
    assert summary["status"] == before["status"] == "self_intersecting"
    after = json.loads((again / "result.json").read_text())
    assert after["params"] == before["params"]
    assert (again / "tube.obj").read_bytes() == (out / "tube.obj").read_bytes()
    assert tomllib.loads((again / "design.lock.toml").read_text())["units"]["length"] == "in"
    assert main(["export", str(tmp_path)]) == 2


@pytest.mark.slow
def test_real_sigint_leaves_resumable_checkpoint(tmp_path):
    import signal
    import time

    out = tmp_path / "r"
    proc = subprocess.Popen([sys.executable, "-m", "ctubes", "run", "fig9-4-normals-apex", "--out", str(out)],
                            cwd=tmp_path, env=ENV, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.time()
    while time.time() - t0 < 120:
        line = proc.stderr.readline()
        if "[normals-and-apex] it" in line:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "--resume" in err and (out / "checkpoint" / "stage-2.json").is_file()
    done = ctubes_cmd("run", "fig9-4-normals-apex", "--out", str(out), "--resume", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "resuming fig9-4-normals-apex: 1 of 2" in done.stderr
    result = json.loads((out / "result.json").read_text())
    assert [s["name"] for s in result["stages"]] == ["plane-normals", "normals-and-apex"]


def test_run_line_network_design_keeps_shared_gluing_curves(tmp_path):
    from ctubes.design import tube_params
    from ctubes.io.mesh import read_obj_groups
    from ctubes.runs.features import main_tube

    out = tmp_path / "beam"
    assert main(["run", "fig20-hollow-beam", "--out", str(out), "--quiet", "--set", "directrix.M=30"]) == 0
    pts, groups = read_obj_groups(out / "tube.obj")
    strips = [g for g in groups if g.startswith("strip_")]
    assert len(strips) == 12  # 4 outer + 4 inner + 4 supports
    result = json.loads((out / "result.json").read_text())
    assert result["network"]["max_strips_per_gluing_curve"] == 3
    assert result["M"] == 30 and result["N"] == 8 and result["max_quad_nonplanarity"] < 1e-10
    # line networks are fabricated now (one part per graph edge)
    assert (out / "strips.svg").is_file() and result["segments"] >= 12
    # the lock file rebuilds the same network tube; its 8 gluing curves are stored once each
    locked = load_design(out / "design.lock.toml")
    net = main_tube(locked, tube_params(locked))
    np.testing.assert_allclose(pts[:30 * 8].reshape(30, 8, 3), net.vertices, atol=1e-11)
    _, flat_groups = read_obj_groups(out / "strips_flat.obj")
    assert len([g for g in flat_groups if g.startswith("strip_")]) == 12


def test_run_folding_design_writes_gif_and_summary(tmp_path):
    out = tmp_path / "fold"
    sets = ["folding.steps=4", "folding.end=0.5", "folding.frames=2", "fabrication.enabled=false"]
    assert main(["run", "fig19-accordion", "--out", str(out), "--quiet", "--max-iterations", "2",
                 *[a for s in sets for a in ("--set", s)]]) == 0
    result = json.loads((out / "result.json").read_text())
    fold = result["folding"]
    assert fold["lobes"] == 3 and fold["complete"] and fold["frames"] == 3 * 4
    assert fold["fold_end"] == [0.5, 0.5, 0.5]
    assert fold["max_rigidity_error"] < 1e-8
    assert sorted(p.name for p in (out / "folding").iterdir()) == ["frame_000.png", "frame_001.png"]
    from PIL import Image

    with Image.open(out / "folding.gif") as gif:
        assert gif.n_frames == 2 * 4 - 2  # there and back, ends not repeated


def test_self_intersecting_tube_is_flagged_before_cutting(tmp_path, capsys):
    out = tmp_path / "bridge"
    assert main(["run", "fig16-bridge-tangency", "--out", str(out), "--max-iterations", "2"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["self_intersections"] > 0
    assert any("intersecting quads" in note and "before cutting" in note for note in result["notes"])
    assert "check the design before cutting" in capsys.readouterr().err


def test_small_network_run_export_and_check_of_its_lock_file(tmp_path, capsys):
    """The command's network path in-process on a 2-tube network: run, re-export on wider sheets, check the lock
    (Fig. 21 itself, from the shell, is the slow test below)."""
    import copy

    from ctubes.design.lock import toml_dumps
    from test_network import SMALL as SMALL_NETWORK

    doc = copy.deepcopy(SMALL_NETWORK)
    doc["network"]["fabrication"] = {"enabled": True, "sheet_width": 120.0, "sheet_height": 120.0}
    design = tmp_path / "net.toml"
    design.write_text(toml_dumps(doc))
    out = tmp_path / "net"
    assert main(["run", str(design), "--out", str(out), "--max-iterations", "2", "--quiet"]) == 0
    first = json.loads((out / "result.json").read_text())
    assert [s["iterations"] for s in first["stages"]] == [2, 2] and first["sheets"] >= 2
    capsys.readouterr()
    assert main(["export", str(out), "--out", str(tmp_path / "wide"), "--set", "network.fabrication.sheet_width=900",
                 "--set", "network.fabrication.sheet_height=600", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["sheets"] < first["sheets"]  # wider sheets, fewer of them
    assert summary["max_mismatch_mm"] == first["max_mismatch_mm"]  # same tubes, not optimized again
    assert main(["check", str(out / "design.lock.toml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["saved_state"] is True


@pytest.mark.slow  # three processes of about 30 s of CPU; the in-process test above is the cheap one
def test_network_run_export_and_check_of_its_lock_file(tmp_path):
    """A tube network (Fig. 21) end to end from the shell: run, re-export with other sheets, check the lock."""
    out = tmp_path / "net"
    proc = ctubes_cmd("run", "fig21-network", "--out", str(out), "--max-iterations", "2", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    first = json.loads((out / "result.json").read_text())
    proc = ctubes_cmd("export", str(out), "--out", str(tmp_path / "wide"), "--set",
                      "network.fabrication.sheet_width=900", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["status"] == "ok" and summary["sheets"] < first["sheets"]  # wider sheets, fewer of them
    assert summary["max_mismatch_mm"] == first["max_mismatch_mm"]  # same tubes, not optimized again
    proc = ctubes_cmd("check", str(out / "design.lock.toml"), "--json", cwd=tmp_path)
    assert proc.returncode == 0 and json.loads(proc.stdout)["saved_state"] is True
