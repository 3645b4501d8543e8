"""``ctubes sweep`` (issue #15): the same rows on a local process pool and on a real Dask LocalCluster, a worker
killed mid-sweep, the Fig. 12 bisection, --resume, Ctrl-C, failed designs as rows, the outputs."""

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ctubes.runs.sweep import bisect, run_sweep, sweep
from ctubes.runs.sweep_exec import pick_task, shape_of, worker_env
from ctubes.runs.sweep_spec import SweepSpec, parse_grid, parse_random, point_id, points, spec_from_table

# Small trefoil lamps: 61 directrix vertices, 10 iterations, no fabrication: about a second a design.
BASE = ["directrix.M=61", "fabrication.enabled=false"]
GRID = {"generatrix.circumradius": [0.2, 0.25, 0.3], "generatrix.sides": [3, 4]}
RUN = {"overrides": BASE, "max_iterations": 10, "render_size": (240, 180), "quiet": True}
# Columns that differ between two runs of the same design: wall-clock times and where it ran.
VOLATILE = {"time_s", "compile_s", "cpu_s", "host", "pid"}


def _same_rows(a, b):
    assert [r["id"] for r in a] == [r["id"] for r in b]
    for ra, rb in zip(a, b, strict=True):
        for k in set(ra) | set(rb):
            if k in VOLATILE:
                continue
            va, vb = ra.get(k), rb.get(k)
            if isinstance(va, float) and isinstance(vb, float):
                assert va == pytest.approx(vb, rel=1e-9, abs=1e-12), (ra["id"], k)
            else:
                assert va == vb, (ra["id"], k)


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """The 6-design sweep on a 2-process local pool, run once for the tests that read it."""
    out = tmp_path_factory.mktemp("sweep") / "local"
    return run_sweep("trefoil-lamp", SweepSpec(grid=GRID), out, workers=2, **RUN)


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  env=worker_env()) as c, distributed.Client(c) as client:
        yield c, client


# --- the spec ----------------------------------------------------------------------------------------------


def test_grid_is_the_product_of_the_values_first_key_slowest():
    pts = points(SweepSpec(grid=parse_grid(["generatrix.circumradius=0.2,0.3", "generatrix.sides=[3, 4, 5]"])))
    assert [(p["generatrix.circumradius"], p["generatrix.sides"]) for p in pts] == [
        (0.2, 3), (0.2, 4), (0.2, 5), (0.3, 3), (0.3, 4), (0.3, 5)]
    assert len({point_id(p) for p in pts}) == 6


def test_random_draws_are_seeded_and_inside_the_range():
    spec = SweepSpec(random=parse_random(["generatrix.circumradius=0.2:0.4"]), samples=5, seed=3)
    a, b = points(spec), points(SweepSpec(random=spec.random, samples=5, seed=3))
    assert a == b
    assert all(0.2 <= p["generatrix.circumradius"] <= 0.4 for p in a)
    assert len({p["generatrix.circumradius"] for p in a}) == 5
    assert points(SweepSpec(random=spec.random, samples=5, seed=4)) != a


def test_a_sweep_table_reads_like_the_flags():
    spec = spec_from_table({"grid": {"generatrix": {"sides": [3, 4]}, "stages.0.max_iterations": [5]},
                            "random": {"generatrix.circumradius": [0.2, 0.3]}, "samples": 2})
    assert spec.grid == {"generatrix.sides": [3, 4], "stages.0.max_iterations": [5]}
    assert spec.random == {"generatrix.circumradius": (0.2, 0.3)} and len(points(spec)) == 4
    b = spec_from_table({"bisect": {"directrix.params.minor_radius": [0.2, 0.21]},
                         "until": {"defect_angle_deg": 0.0}, "tol": 1e-5}).bisect
    assert (b.key, b.lo, b.hi, b.metric, b.value, b.tol) == ("directrix.params.minor_radius", 0.2, 0.21,
                                                            "defect_angle_deg", 0.0, 1e-5)
    with pytest.raises(Exception, match="griid"):
        spec_from_table({"griid": {}})
    with pytest.raises(Exception, match="nothing to vary"):
        SweepSpec()


def _simulate(tasks, workers: int) -> list:
    """The local pool's choices (pick_task) on fake designs: ``(start, end, worker, shape)`` of each.

    A design costs 1 in a process that ran its shape, 2 read from the disk cache, 6 compiled: what a sweep worker pays.
    """
    queue, mine, finished, runs = list(tasks), [set() for _ in range(workers)], set(), []
    running = []  # (end, worker, shape)
    now = 0.0
    while queue or running:
        for w in range(workers):
            if not queue or any(rw == w for _, rw, _ in running):
                continue
            k = pick_task(queue, mine[w], finished, {s for _, _, s in running})
            if k is not None:
                shape = shape_of(queue.pop(k))
                cost = 1 if shape in mine[w] else 2 if shape in finished else 6
                running.append((now + cost, w, shape))
                runs.append((now, now + cost, w, shape))
                mine[w].add(shape)
        end, w, shape = min(running)
        running.remove((end, w, shape))
        now = end
        finished.add(shape)
    return runs


def test_the_local_pool_compiles_each_shape_once_and_keeps_shapes_on_their_worker():
    grid = {"generatrix.circumradius": [0.2, 0.3], "generatrix.sides": [3, 4, 5], "directrix.K": [12, 18]}
    assert shape_of({"point": points(SweepSpec(grid=grid))[0]}) == '{"directrix.K": 12, "generatrix.sides": 3}'
    for order in (grid, dict(reversed(list(grid.items())))):  # radius slowest: shapes come twice; fastest: in pairs
        tasks = [{"point": p} for p in points(SweepSpec(grid=order))]
        runs = _simulate(tasks, workers=2)
        assert len(runs) == len(tasks) == 12
        first = {}
        for start, end, _, shape in sorted(runs):
            first.setdefault(shape, (start, end))
            assert start >= first[shape][1] or (start, end) == first[shape]  # no second one while the first compiles
        assert sum(end - start == 6 for start, end, _, _ in runs) == 6  # each of the 6 shapes compiled once
        assert sum(end - start == 1 for start, end, _, _ in runs) == 6  # and its second design found it in memory
        assert {w for _, _, w, _ in runs} == {0, 1}
        assert max(end for _, end, _, _ in runs) == (6 * 6 + 6 * 1) / 2  # the compilations first: no idle worker
    one_shape = _simulate([{"point": {"generatrix.circumradius": r}} for r in (0.2, 0.25, 0.3)], workers=2)
    assert [end - start for start, end, _, _ in sorted(one_shape)] == [6, 1, 2]  # the 2nd waits for the 1st


def test_workers_that_fill_the_cores_are_pinned_one_to_each(monkeypatch):
    from ctubes.runs import sweep_exec

    monkeypatch.setattr(sweep_exec.os, "sched_getaffinity", lambda pid: {2, 5}, raising=False)
    assert [sweep_exec._worker_core(w, 2) for w in range(2)] == [2, 5]
    assert [sweep_exec._worker_core(w, 3) for w in range(3)] == [2, 5, 2]
    assert sweep_exec._worker_core(0, 1) is None  # a core to spare: XLA's compile threads may use it


# --- running -----------------------------------------------------------------------------------------------


def test_local_pool_writes_a_row_and_a_run_folder_per_design(local_sweep):
    rows, out = local_sweep.rows, local_sweep.out_dir
    assert len(rows) == 6 and all(r["exit_code"] == 0 for r in rows), [r["error"] for r in rows]
    assert len({r["pid"] for r in rows}) == 2  # both processes worked
    for r in rows:
        result = json.loads((out / r["run"] / "result.json").read_text())
        assert result["strips"] == r["generatrix.sides"] == r["strips"]
        assert r["objective"] == result["objective"] and r["closure_error"] == result["closure_error"]
        assert r["iterations"] == sum(s["iterations"] for s in result["stages"]) <= 10
        assert (out / r["run"] / "render.png").is_file()
    table = list(csv.DictReader((out / "sweep.csv").open()))
    assert [t["id"] for t in table] == [r["id"] for r in rows]
    assert float(table[0]["generatrix.circumradius"]) == 0.2 and table[0]["defect_angle_deg"]
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["keys"] == list(GRID) and doc["rows"] == json.loads(json.dumps(rows)) and not doc["interrupted"]
    page = (out / "sweep.html").read_text()
    assert page.count("<figure>") == 6 and page.count("/render.png") == 6
    assert 'class="sweep"' in page and "data:image/png;base64," in page  # sortable table, scatter plots


def test_a_dask_local_cluster_gives_the_rows_of_the_local_pool(local_sweep, cluster, tmp_path):
    _, client = cluster
    frame = sweep("trefoil-lamp", GRID, client=client, out=tmp_path, as_frame=False, **RUN)
    _same_rows(frame, local_sweep.rows)
    assert len({r["pid"] for r in frame} - {r["pid"] for r in local_sweep.rows}) >= 1  # ran elsewhere
    assert json.loads((tmp_path / "sweep.json").read_text())["backend"] == "dask"


def _kill_when_running(pids_running, killed: list, timeout=120.0):
    """Kill (SIGKILL) the first worker process seen running a design; its pid goes into ``killed``."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout and not killed:
        for pid in pids_running():
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
            return
        time.sleep(0.05)


def test_a_worker_killed_mid_sweep_on_dask_every_design_still_finishes_once(cluster, tmp_path):
    c, client = cluster

    def running():
        busy = {addr for addr, keys in client.processing().items() if keys}
        started = (tmp_path / "runs").is_dir() and any((tmp_path / "runs").iterdir())
        return [n.process.pid for n in c.workers.values() if started and n.worker_address in busy]

    killed: list = []
    killer = threading.Thread(target=_kill_when_running, args=(running, killed))
    killer.start()
    rows = sweep("trefoil-lamp", {"generatrix.circumradius": [0.2, 0.22, 0.24, 0.26]}, client=client,
                 out=tmp_path, as_frame=False, **RUN)
    killer.join()
    assert killed, "no worker was seen running a design"
    assert [r["exit_code"] for r in rows] == [0] * 4, [r["error"] for r in rows]
    assert len({r["id"] for r in rows}) == 4
    assert killed[0] not in {r["pid"] for r in rows}  # what the killed worker ran was run again elsewhere
    client.wait_for_workers(2, timeout=60)  # the nanny restarts it


@pytest.mark.slow  # a second pool of spawned processes: about 15 s
def test_a_local_worker_killed_mid_sweep_every_design_still_finishes_once(tmp_path):
    psutil = pytest.importorskip("psutil")

    def running():
        started = (tmp_path / "runs").is_dir() and any((tmp_path / "runs").iterdir())
        kids = [p for p in psutil.Process().children() if "spawn_main" in " ".join(p.cmdline())]
        return [kids[0].pid] if started and kids else []

    killed: list = []
    killer = threading.Thread(target=_kill_when_running, args=(running, killed))
    killer.start()
    result = run_sweep("trefoil-lamp", SweepSpec(grid={"generatrix.circumradius": [0.2, 0.22, 0.24]}), tmp_path,
                       workers=2, **RUN)
    killer.join()
    assert killed
    assert [r["exit_code"] for r in result.rows] == [0] * 3, [r["error"] for r in result.rows]
    assert killed[0] not in {r["pid"] for r in result.rows}


def test_bisection_finds_the_closing_ratio_of_fig12_in_few_runs(tmp_path):
    res = bisect("fig12-rmf", "directrix.params.minor_radius", 0.2, 0.21, "defect_angle_deg", 0.0, tol=1e-6,
                 out=tmp_path, workers=0, fabrication=False, render_size=(160, 120), quiet=True)
    b = res.bisection
    assert b["converged"], b
    assert b["found"] == pytest.approx(0.2054, abs=1e-4)
    assert b["runs"] == len(res.rows) <= 12
    assert b["bracket"][1] - b["bracket"][0] <= 1e-6
    best = min(res.rows, key=lambda r: abs(r["directrix.params.minor_radius"] - b["found"]))
    assert min(best["defect_angle_deg"], 360 - best["defect_angle_deg"]) < 0.01  # the frame closes there


def test_bisection_says_when_nothing_is_bracketed(tmp_path):
    res = bisect("fig12-rmf", "directrix.params.minor_radius", 0.2, 0.2005, "defect_angle_deg", 0.0,
                 out=tmp_path, workers=0, fabrication=False, render_size=(160, 120), quiet=True)
    assert not res.bisection["converged"] and "same sign" in res.bisection["message"]
    assert res.bisection["runs"] == 2


def test_resume_runs_only_the_designs_not_finished(local_sweep, tmp_path):
    out = tmp_path / "again"
    shutil.copytree(local_sweep.out_dir, out)
    doc = json.loads((out / "sweep.json").read_text())
    kept, dropped = doc["rows"][:4], doc["rows"][4:]
    doc["rows"] = kept + [{**dropped[0], "status": "interrupted"}]  # one interrupted, one never reached
    (out / "sweep.json").write_text(json.dumps(doc))
    result = run_sweep("trefoil-lamp", SweepSpec(grid=GRID), out, workers=0, resume=True, **RUN)
    assert [r["id"] for r in result.rows] == [r["id"] for r in local_sweep.rows]
    assert result.rows[:4] == kept  # not run again: the same times and processes
    assert {r["pid"] for r in result.rows[4:]} == {os.getpid()}  # run now, here
    _same_rows(result.rows, local_sweep.rows)


def test_a_failed_design_is_a_row_with_its_error_and_the_others_go_on(tmp_path, monkeypatch):
    import ctubes.runs.pipeline as pipeline

    zero = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]  # validates, but the tube is degenerate: the run refuses it
    two = [[0.0, 0.0], [0.3, 0.0]]  # a closed polygon of two points: refused when loading
    triangle = [[0.3, 0.0], [-0.15, 0.26], [-0.15, -0.26]]
    crash = [[0.31, 0.0], [-0.15, 0.26], [-0.15, -0.26]]  # the run raises (a bug, simulated)
    real = pipeline.run_design

    def run_design(design, out, *args, **kwargs):
        if "0.31" in Path(out).name:  # the run folder is named by the point's values
            raise RuntimeError("simulated crash")
        return real(design, out, *args, **kwargs)

    monkeypatch.setattr(pipeline, "run_design", run_design)
    rows = sweep("trefoil-lamp", {"generatrix.points": [zero, two, triangle, crash]}, out=tmp_path, workers=0,
                 as_frame=False, **{**RUN, "overrides": [*BASE, 'generatrix.kind="polygon"']})
    assert [r["exit_code"] != 0 for r in rows] == [True, True, False, True]
    assert rows[0]["status"] in ("failed", "bad_input") and rows[0]["error"]
    assert rows[1]["status"] == "bad_input" and "generatrix.points" in rows[1]["error"]
    assert rows[2]["error"] == "" and rows[2]["strips"] == 3
    assert rows[3]["status"] == "error" and "RuntimeError: simulated crash" in rows[3]["error"]
    assert rows[0]["generatrix.points"] == zero  # the swept value is in the row
    table = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert [t["status"] for t in table] == [r["status"] for r in rows] and "simulated crash" in table[3]["error"]
    assert 'class="bad"' in (tmp_path / "sweep.html").read_text()


def test_cli_sweep_of_a_design_file_with_a_sweep_table(tmp_path, capsys):
    from ctubes.cli import main
    from ctubes.design import gallery

    text = gallery.text("trefoil-lamp") + '\n[sweep]\ngrid = { "generatrix.sides" = [3, 4] }\n'
    path = tmp_path / "lamp.toml"
    path.write_text(text)
    code = main(["sweep", str(path), "--workers", "0", "--out", str(tmp_path / "s"), "--max-iterations", "5",
                 "--set", "directrix.M=61", "--no-fabrication", "-q", "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["generatrix.sides"] for r in doc["rows"]] == [3, 4] and doc["bisection"] is None
    lock = (tmp_path / "s" / doc["rows"][1]["run"] / "design.lock.toml").read_text()
    assert "sides = 4" in lock and "[sweep]" not in lock  # each run is an ordinary design
    assert main(["sweep", str(path), "--grid", "generatrix.sides=2", "--workers", "0", "-q",
                 "--out", str(tmp_path / "t"), "--no-fabrication"]) == 3  # a failed row: exit code 3


def test_a_tube_network_design_is_swept_like_a_tube(tmp_path):
    rows = sweep("fig21-network", {"network.connector.circumradius": [0.05, 0.06]}, out=tmp_path, workers=0,
                 max_iterations=2, fabrication=False, render_size=(160, 120), as_frame=False)
    assert [r["exit_code"] for r in rows] == [0, 0], [r["error"] for r in rows]
    for r in rows:
        result = json.loads((tmp_path / r["run"] / "result.json").read_text())
        assert result["kind"] == "network" and r["objective"] == result["objective"]
    assert rows[0]["objective"] != rows[1]["objective"]


@pytest.mark.slow  # two command-line sweeps in subprocesses: about 30 s
def test_ctrl_c_stops_the_sweep_and_resume_finishes_it(tmp_path):
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "ctubes.cli", "sweep", "trefoil-lamp", "--grid",
           "generatrix.circumradius=0.2,0.22,0.24,0.26", "--set", "directrix.M=61", "--max-iterations", "10",
           "--no-fabrication", "--workers", "1", "--out", str(out), "-q"]
    proc = subprocess.Popen(cmd, start_new_session=True, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120 and proc.poll() is None:
        if (out / "sweep.json").is_file() and json.loads((out / "sweep.json").read_text())["rows"]:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole process group
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["interrupted"] and 1 <= len(doc["rows"]) < 4
    done = {r["id"]: r for r in doc["rows"] if r["status"] != "interrupted"}
    again = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    assert [r["exit_code"] for r in rows] == [0] * 4
    assert all(rows_by == done[rows_by["id"]] for rows_by in rows if rows_by["id"] in done)


def test_import_ctubes_does_not_import_the_sweep_or_dask():
    code = ("import sys, ctubes; assert 'distributed' not in sys.modules and 'ctubes.runs.sweep' not in sys.modules; "
            "f = ctubes.sweep; assert callable(f) and 'distributed' not in sys.modules; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "ok", out.stderr


def test_metric_columns_are_numbers_or_empty(local_sweep):
    for r in local_sweep.rows:
        for k in ("objective", "closure_error", "defect_angle_deg", "max_quad_nonplanarity"):
            assert isinstance(r[k], float) and math.isfinite(r[k])
        assert r["segments"] is None and r["sheets"] is None and r["material_use"] is None  # fabrication off
        assert r["self_intersections"] == 0
    header = Path(local_sweep.out_dir / "sweep.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == [*GRID, "id"] and "material_use" in header and "self_intersections" in header


def test_the_python_api_returns_a_dataframe_of_the_rows(local_sweep, tmp_path):
    import pandas as pd

    out = tmp_path / "frame"
    shutil.copytree(local_sweep.out_dir, out)  # every design finished: resume reads the rows, runs nothing
    frame = sweep("trefoil-lamp", GRID, out=out, workers=0, resume=True, **RUN)
    assert isinstance(frame, pd.DataFrame)
    assert len(frame) == len(local_sweep.rows) == 6
    assert {"generatrix.circumradius", "generatrix.sides", "status", "iterations", "closure_error", "sheets"} <= set(
        frame.columns)
    assert list(frame["generatrix.circumradius"]) == [r["generatrix.circumradius"] for r in local_sweep.rows]
    assert frame["iterations"].tolist() == [r["iterations"] for r in local_sweep.rows]
    rows = sweep("trefoil-lamp", GRID, out=out, workers=0, resume=True, as_frame=False, **RUN)
    assert isinstance(rows, list) and rows == frame.to_dict("records") == local_sweep.rows
