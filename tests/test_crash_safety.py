"""Crash safety of a run folder (issue #16): ``kill -9`` then ``--resume``, one run per folder, environment
failures (exit 74) that lose nothing, stale files of an earlier run, names that would leave ``ctubes-out/``."""

from __future__ import annotations

import errno
import json
import os
import random
import shlex
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from ctubes.cli import main
from ctubes.design.statuses import exit_code
from ctubes.optimize.solver import load_checkpoint
from ctubes.runs.folder import EXIT_ENVIRONMENT, LOCK_NAME, STAGING_NAME, folder_lock

DESIGN = """
[design]
name = "crash"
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
max_iterations = %d
gtol = 1e-14
ftol = 1e-16
[[stages.terms]]
name = "target_fit"
[[stages.terms]]
name = "closure"
weight = 10.0
[[stages]]
name = "second"
variables = ["plane_normals"]
max_iterations = %d
gtol = 1e-14
ftol = 1e-16
[[stages.terms]]
name = "closure_exact"
[[stages.terms]]
name = "normal_smoothness"
[fabrication]
enabled = false
"""

# The child runs the CLI with checkpoints every 0.1 s, so that a kill at any moment has one to resume from.
CHILD = ("import sys, ctubes.optimize.solver as s; s.CHECKPOINT_EVERY = 0.1; from ctubes.cli import main; "
         "sys.exit(main(sys.argv[1:]))")


def _design(tmp_path, first=200, second=200) -> Path:
    path = tmp_path / "crash.toml"
    path.write_text(DESIGN % (first, second))
    return path


def _assert_whole(folder: Path) -> None:
    """Every file a run names is complete: JSON and TOML parse, PNGs end with IEND, OBJs end with a newline."""
    for p in folder.rglob("*"):
        if not p.is_file() or (p.name.startswith(".") and p.name.endswith(".tmp")):
            continue  # an interrupted atomic write's temporary: never a named file, removed by the next run
        data = p.read_bytes()
        if p.suffix == ".json":
            json.loads(data)
        elif p.suffix == ".toml":
            tomllib.loads(data.decode())
        elif p.suffix == ".png":
            assert data.startswith(b"\x89PNG") and data.endswith(b"IEND\xaeB`\x82"), p
        elif p.suffix in (".obj", ".html"):
            assert data.endswith(b"\n"), p


def _wait_for(path: Path, proc, timeout=120.0) -> None:
    """Until ``path`` holds something or the run ends."""
    t0 = time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < timeout:
        if path.is_file() and path.stat().st_size:
            return
        time.sleep(0.02)


# Attempt 0 kills the run as it starts, attempt 1 once its optimization is under way; the other random moments
# (about 4 s of CPU each: a child process and a resumed run) are under ``-m slow``.
@pytest.mark.parametrize("attempt", [0, 1, *(pytest.param(a, marks=pytest.mark.slow) for a in range(2, 5))])
def test_kill_9_at_a_random_moment_then_resume(tmp_path, attempt):
    design, out = _design(tmp_path), tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, "run", str(design), "--out", str(out), "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for(out / LOCK_NAME, proc)
    if attempt:  # the first kill comes as the run starts; the others once the optimization is under way
        _wait_for(out / "checkpoint" / "stage-1.json", proc)
        time.sleep(random.Random(attempt).uniform(0.0, 2.0))  # in a stage, between them or in the outputs
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _assert_whole(out)
    checkpoints = {p.name: load_checkpoint(p) for p in (out / "checkpoint").glob("stage-*.json")}
    code = main(["run", str(design), "--out", str(out), "--resume", "--quiet"])
    _assert_whole(out)
    result = json.loads((out / "result.json").read_text())
    assert result["status"] not in ("failed", "interrupted") and code == exit_code(result["status"])
    assert [s["name"] for s in result["stages"]] == ["first", "second"]
    for name, ckpt in checkpoints.items():
        stage = result["stages"][int(name[6:-5]) - 1]
        # the work checkpointed before the kill is kept: the resumed stage counts it and its history starts with it
        assert stage["iterations"] >= ckpt["iteration"]
        assert stage["history"][:len(ckpt["history"])] == ckpt["history"]
    assert not (out / "progress.json").exists() and not (out / "checkpoint").exists()
    assert not (out / STAGING_NAME).exists() and not list(out.glob(".*.tmp"))


def test_a_folder_in_use_is_refused_and_its_lock_breaks_when_the_owner_is_gone(tmp_path, capsys):
    design, out = _design(tmp_path, 3, 3), tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from pathlib import Path; "
                               "from ctubes.runs.folder import folder_lock\nwith folder_lock(Path(sys.argv[1])):\n"
                               "    print('held', flush=True); time.sleep(600)", str(out)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(["run", str(design), "--out", str(out), "--quiet"]) == EXIT_ENVIRONMENT
        err = capsys.readouterr().err
        assert f"in use by another ctubes run (pid {holder.pid}" in err and str(out) in err
        assert not (out / "result.json").exists()  # refused before any work: nothing interleaved
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert (out / LOCK_NAME).read_text().split()[0] == str(holder.pid)  # the dead owner's pid is still written
    assert main(["run", str(design), "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "result.json").read_text())["design"] == "crash"


def test_the_same_process_cannot_take_a_held_folder_twice(tmp_path):
    with folder_lock(tmp_path), pytest.raises(Exception, match="in use by another ctubes run"):
        with folder_lock(tmp_path):
            pass
    with folder_lock(tmp_path):  # released
        pass


def test_resume_on_a_finished_folder_says_so_and_does_not_recompute(tmp_path, capsys, monkeypatch):
    design, out = _design(tmp_path, 3, 3), tmp_path / "run"
    assert main(["run", str(design), "--out", str(out), "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    import ctubes.runs.pipeline as pipeline

    monkeypatch.setattr(pipeline, "_optimizer", lambda: pytest.fail("a finished run was optimized again"))
    assert main(["run", str(design), "--out", str(out), "--resume"]) == 0
    assert "holds a finished run of 'crash': nothing to resume" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


def test_an_interrupted_run_prints_the_command_that_continues_it(tmp_path, capsys, monkeypatch):
    import ctubes.runs.pipeline as pipeline

    real = pipeline._optimizer()

    def interrupt(params, stage, **kw):
        raise KeyboardInterrupt

    design, out = _design(tmp_path, 3, 3), tmp_path / "run dir"
    monkeypatch.setattr(pipeline, "_optimizer", lambda: interrupt)
    assert main(["run", str(design), "--out", str(out), "--set", "stages.0.max_iterations=2",
                 "--max-iterations", "3"]) == 130
    err = capsys.readouterr().err
    hint = shlex.join(["ctubes", "run", str(design), "--set", "stages.0.max_iterations=2", "--max-iterations", "3",
                       "--out", str(out), "--resume"])
    assert f"continue with `{hint}`" in err
    monkeypatch.setattr(pipeline, "_optimizer", lambda: real)
    assert main([*shlex.split(hint)[1:], "--quiet"]) == 0  # the printed command continues the run
    assert json.loads((out / "result.json").read_text())["stages"][0]["iterations"] <= 2


def test_an_output_path_that_is_a_file_is_an_environment_failure(tmp_path, capsys):
    design, out = _design(tmp_path, 3, 3), tmp_path / "taken"
    out.write_text("mine")
    assert main(["run", str(design), "--out", str(out), "--quiet"]) == EXIT_ENVIRONMENT
    err = capsys.readouterr().err
    assert f"{out}: is a file, not a folder" in err and "Traceback" not in err
    assert out.read_text() == "mine"


def _failing_fsync(monkeypatch, code: int, where) -> None:
    """``os.fsync`` fails with ``code`` for the files ``where(path)`` selects (a full disk, a read-only folder)."""
    real = os.fsync

    def fsync(fd):
        if where(os.readlink(f"/proc/self/fd/{fd}")):
            raise OSError(code, os.strerror(code))
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc to name the file of a descriptor")
@pytest.mark.parametrize(("code", "where", "says"), [
    (errno.ENOSPC, lambda p: STAGING_NAME in p and "render" in p, "the disk is full"),
    (errno.EROFS, lambda p: "progress.json" in p, "the file system is read-only"),
])
def test_a_full_disk_or_read_only_folder_loses_nothing_of_the_previous_run(tmp_path, capsys, monkeypatch, code,
                                                                           where, says):
    design, out = _design(tmp_path, 3, 3), tmp_path / "run"
    assert main(["run", str(design), "--out", str(out), "--quiet"]) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != LOCK_NAME}
    capsys.readouterr()
    _failing_fsync(monkeypatch, code, where)
    assert main(["run", str(design), "--out", str(out), "--quiet", "--set", "stages.0.max_iterations=2"]) == 74
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err
    assert (str(out / "render.png") in err) if code == errno.ENOSPC else (str(out / "progress.json") in err)
    monkeypatch.undo()
    # the new run's resumable state (progress.json, its checkpoint, the lock file of its state) aside, every file of
    # the previous run is as it was
    resumable = ("design.lock.toml", "progress.json", "checkpoint")
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != LOCK_NAME
             and p.relative_to(out).parts[0] not in resumable}
    before = {k: v for k, v in before.items() if k.parts[0] not in resumable}
    assert after == before and not (out / STAGING_NAME).exists()


def test_files_of_an_earlier_run_that_this_run_did_not_write_are_removed(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    # a folder of an older ctubes (no .ctubes-files): its result.json lists its files
    (out / "strips_sheet3.svg").write_text("<svg/>")
    (out / "result.json").write_text(json.dumps({"design": "trefoil-lamp", "files": {
        "svg_sheet3": "strips_sheet3.svg", "outside": "../keep.txt"}}))
    (tmp_path / "keep.txt").write_text("not in the run folder")
    (out / "notes.txt").write_text("the user's own file")
    design = _design(tmp_path, 3, 3)
    assert main(["run", str(design), "--out", str(out), "--quiet"]) == 0
    assert not (out / "strips_sheet3.svg").exists() and (out / "history.png").is_file()
    assert (out / "notes.txt").is_file() and (tmp_path / "keep.txt").is_file()
    # a run without stages writes no history.png: the earlier one goes (listed in .ctubes-files)
    nostages = tmp_path / "nostages.toml"
    nostages.write_text(DESIGN.split("[[stages]]")[0] + "[fabrication]\nenabled = false\n")
    assert main(["run", str(nostages), "--out", str(out), "--quiet"]) == 0
    assert not (out / "history.png").exists() and (out / "tube.obj").is_file()
    listed = json.loads((out / ".ctubes-files").read_text())
    assert "history.png" not in listed and "tube.obj" in listed and (out / "notes.txt").is_file()


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/escaped-abs", "a/b"])
def test_a_design_name_never_chooses_a_folder_outside_ctubes_out(tmp_path, capsys, monkeypatch, name):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    design = tmp_path / "named.toml"
    design.write_text(DESIGN.replace('name = "crash"', f"name = {json.dumps(name)}") % (3, 3))
    assert main(["run", str(design), "--quiet"]) == 2
    assert "design.name" in capsys.readouterr().err
    assert not list(tmp_path.rglob("escaped*")) and not (work / "ctubes-out").exists()


def test_a_finished_network_run_removes_its_progress_and_is_not_resumed(tmp_path, monkeypatch, capsys):
    import ctubes.runs.network as network_run
    from ctubes.runs.network import run_network_design
    from test_network import SMALL

    overrides = ["network.stages.0.max_iterations=3", "network.stages.1.max_iterations=4"]
    out = tmp_path / "net"
    first = run_network_design(SMALL, out, quiet=True, render_size=(120, 90), overrides=overrides)
    assert first.exit_code == exit_code(first.status) and first.status != "failed"
    assert not (out / "progress.json").exists() and not (out / "checkpoint").exists()  # done: nothing to resume
    before = (out / "result.json").read_bytes()
    monkeypatch.setattr(network_run, "optimize_network", lambda *a, **k: pytest.fail("optimized again"))
    again = run_network_design(SMALL, out, quiet=False, render_size=(120, 90), overrides=overrides, resume=True)
    assert again.exit_code == first.exit_code and "nothing to resume" in capsys.readouterr().err
    assert (out / "result.json").read_bytes() == before
