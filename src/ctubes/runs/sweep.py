"""Design studies: run many variants of one design and tabulate them (``ctubes sweep``).

A sweep folder::

    sweep.csv  sweep.json  sweep.html  runs/<point id>/  (one ordinary run folder per design)

``sweep.json`` is rewritten after every design, so an interrupted sweep keeps what finished and
``resume=True`` runs only the rest. A design that fails is a row with its ``status`` and ``error``;
the others go on. See ``docs/sweeps.md``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ctubes.errors import CTubeError, InvalidInputError
from ctubes.io.atomic import atomic_write_text
from ctubes.runs.outcome import EXIT_BAD_INPUT, jsonable
from ctubes.runs.sweep_exec import COLUMNS, DaskBackend, InProcess, LocalPool, row_ok
from ctubes.runs.sweep_load import design_name, load_recipe, load_sweep_design, recipe
from ctubes.runs.sweep_spec import Bisection, SweepSpec, override_strings, point_id, points

__all__ = ["SweepResult", "bisect", "design_name", "load_sweep_design", "run_sweep", "sweep"]

NO_METRICS = ("failed", "bad_input", "error", "interrupted")  # rows whose metrics are not those of their design
UNFINISHED = ("interrupted",)  # what --resume runs again (every other row is a finished design)
ANGLE_METRICS = ("defect_angle_deg",)  # compared modulo 360 degrees


@dataclass
class SweepResult:
    """What a sweep produced.

    Attributes
    ----------
    rows : list of dict
        One per design, in point order: the swept values (columns named by key path), then :data:`COLUMNS`.
    keys : list of str
        The swept key paths.
    out_dir : Path
    interrupted : bool
    bisection : dict or None
        For a bisection: ``key``, ``metric``, ``value``, ``found``, ``bracket``, ``runs``, ``converged``.
    """

    rows: list
    keys: list
    out_dir: Path
    interrupted: bool = False
    bisection: dict | None = None
    wall_s: float = 0.0
    backend: str = "local"

    @property
    def failed(self) -> list:
        """The rows of designs whose run did not exit 0 (failed, bad input, a crash, self-intersecting...)."""
        return [r for r in self.rows if not row_ok(r)]


def _backend(workers, client, scheduler, dask):
    if client is not None or scheduler or dask:
        return DaskBackend(client=client, scheduler=scheduler, workers=workers)
    if workers == 0:
        return InProcess()
    return LocalPool(workers or 1)


def _read_previous(out_dir: Path) -> dict:
    path = out_dir / "sweep.json"
    if not path.is_file():
        return {}
    try:
        rows = json.loads(path.read_text())["rows"]
    except (OSError, ValueError, KeyError):
        return {}
    return {r["id"]: r for r in rows if r.get("status") not in UNFINISHED}


def _same_values(row: dict, point: dict) -> bool:
    return all(json.dumps(jsonable(row.get(k))) == json.dumps(jsonable(v)) for k, v in point.items())


def _progress(total: int, quiet: bool):
    from tqdm import tqdm
    return tqdm(total=total, disable=quiet, unit="design", desc="sweep", file=sys.stderr, dynamic_ncols=True)


def run_sweep(source, spec: SweepSpec, out=None, *, overrides=(), workers=None, client=None, scheduler=None,
              dask=False, resume=False, max_iterations=None, fabrication=None, render_size=(900, 700),
              quiet=False, html=True, metrics=None) -> SweepResult:
    """Run every point of a grid / random sweep (or a bisection, when ``spec.bisect`` is set).

    Parameters
    ----------
    source : str or Path
        A design file or a built-in example name.
    spec : SweepSpec
    out : str or Path, optional
        The sweep folder; default ``./ctubes-sweep/<design name>``.
    overrides : list of str
        ``--set`` edits applied to every design before the swept values.
    workers : int, optional
        Processes of the local pool (default 1; 0 runs the designs in this process), or of a new
        ``LocalCluster`` when ``dask``.
    client, scheduler, dask
        A ``distributed.Client``, a scheduler address, or True for a new LocalCluster: run on Dask.
    resume : bool
        Keep the finished rows of ``out/sweep.json`` and run only the others (interrupted runs continue
        from their checkpoints).
    fabrication : bool, optional
        False skips the fabrication files of every design; default: as the design says.
    metrics : list of str, optional
        The metrics plotted in ``sweep.html`` (default objective, closure error, defect angle, time).

    Returns
    -------
    SweepResult
    """
    out_dir = Path(out) if out is not None else Path("ctubes-sweep") / design_name(source)
    out_dir.mkdir(parents=True, exist_ok=True)
    opts = {"fabrication": True if fabrication is None else bool(fabrication), "render_size": render_size}
    backend = _backend(workers, client, scheduler, dask)
    try:
        if spec.bisect is not None:
            result = _run_bisection(source, spec.bisect, out_dir, backend, overrides, max_iterations, opts, quiet,
                                    resume)
        else:
            result = _run_grid(source, spec, out_dir, backend, overrides, max_iterations, opts, quiet, resume)
    finally:
        backend.close(cancel=True)
    if html:
        from ctubes.runs.sweep_html import write_sweep_html
        write_sweep_html(result, out_dir / "sweep.html", metrics=metrics)
    return result


def _tasks(source, pts, out_dir, overrides, max_iterations, opts, resume, rows_by_id):
    """Load every point's design here (bad values become rows at once); the rest become tasks."""
    tasks = []
    for point in pts:
        pid = point_id(point)
        row = {**point, "id": pid, "run": f"runs/{pid}"}
        try:
            r = recipe(source, [*overrides, *override_strings(point)], max_iterations)
            load_recipe(r)
        except CTubeError as exc:
            rows_by_id[pid] = {**{c: None for c in COLUMNS}, **row, "status": "bad_input",
                               "exit_code": EXIT_BAD_INPUT, "error": str(exc)}
            continue
        # absolute: a Dask worker's working directory is not ours (with a shared disk the folder is the same)
        tasks.append({"id": pid, "recipe": r, "out": str((out_dir / "runs" / pid).resolve()), "resume": resume,
                      "point": point, **opts})
    return tasks


def _run_grid(source, spec, out_dir, backend, overrides, max_iterations, opts, quiet, resume) -> SweepResult:
    started = time.perf_counter()
    pts = points(spec)
    ids = [point_id(p) for p in pts]
    if len(set(ids)) != len(ids):
        raise InvalidInputError("sweep: two points have the same values; remove the repeated grid values")
    previous = _read_previous(out_dir) if resume else {}
    rows_by_id = {pid: previous[pid] for pid, p in zip(ids, pts, strict=True)
                  if pid in previous and _same_values(previous[pid], p)}
    todo = [p for pid, p in zip(ids, pts, strict=True) if pid not in rows_by_id]
    result = SweepResult(rows=[], keys=spec.keys, out_dir=out_dir, backend=backend.name)
    backend.start(len(todo))  # the workers start up while the designs load here
    tasks = _tasks(source, todo, out_dir, overrides, max_iterations, opts, resume, rows_by_id)
    bar = _progress(len(pts), quiet)
    bar.update(len(pts) - len(tasks))
    try:
        for task, row in backend.run(tasks):
            rows_by_id[task["id"]] = _row(task, row, out_dir)
            bar.update(1)
            bar.set_postfix(failed=sum(not row_ok(r) for r in rows_by_id.values()), refresh=False)
            _write_tables(_ordered(rows_by_id, ids, pts), spec.keys, out_dir)
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        bar.close()
    result.rows = _ordered(rows_by_id, ids, pts)
    result.wall_s = time.perf_counter() - started
    _write_tables(result.rows, spec.keys, out_dir, result)
    return result


def _ordered(rows_by_id, ids, pts) -> list:
    return [rows_by_id[pid] for pid in ids if pid in rows_by_id]


def _row(task, row: dict, out_dir: Path) -> dict:
    """A worker's row with the point's values in front; its files written here when the worker's disk is not ours."""
    run_dir = Path(task["out"])
    for name, data in (row.pop("artifacts", None) or {}).items():
        if not (run_dir / name).is_file():
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / name).write_bytes(data)
    row = {**task["point"], **{c: row.get(c) for c in COLUMNS}, "host": row.get("host"), "pid": row.get("pid"),
           "cpu_s": row.get("cpu_s")}
    row["id"], row["run"] = task["id"], f"runs/{task['id']}"
    return row


def _write_tables(rows, keys, out_dir: Path, result: SweepResult | None = None) -> None:
    columns = [*keys, *COLUMNS]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({c: "" if r.get(c) is None else r.get(c) for c in columns})
    atomic_write_text(out_dir / "sweep.csv", buf.getvalue())
    doc = {"keys": keys, "columns": columns, "rows": rows}
    if result is not None:
        doc.update(wall_s=result.wall_s, backend=result.backend, interrupted=result.interrupted,
                   bisection=result.bisection)
    atomic_write_text(out_dir / "sweep.json", json.dumps(jsonable(doc), indent=2) + "\n")


# --- bisection ---------------------------------------------------------------------------------------------


def _residual(row: dict, b: Bisection) -> float | None:
    """Signed distance of the row's metric from the target; angles are wrapped into [-180, 180)."""
    v = row.get(b.metric)
    # a usable tube's metric counts even when the tube is unfit to cut (self-intersecting, too small to fabricate)
    if row.get("status") in NO_METRICS or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    d = float(v) - b.value
    return ((d + 180.0) % 360.0) - 180.0 if b.metric in ANGLE_METRICS else d


def _next_x(a, fa, c, fc, tol) -> float:
    """Regula falsi point of the bracket, kept at least tol/2 inside it so that the bracket always shrinks."""
    x = c - fc * (c - a) / (fc - fa) if fc != fa else 0.5 * (a + c)
    lo, hi = min(a, c), max(a, c)
    margin = min(0.5 * tol, 0.25 * (hi - lo))
    return min(max(x, lo + margin), hi - margin)


def _run_bisection(source, b: Bisection, out_dir, backend, overrides, max_iterations, opts, quiet, resume):
    """Illinois-safeguarded false position on the bracket ``[lo, hi]``: far fewer runs than halving."""
    started = time.perf_counter()
    result = SweepResult(rows=[], keys=[b.key], out_dir=out_dir, backend=backend.name)
    previous = _read_previous(out_dir) if resume else {}
    bar = _progress(None, quiet)

    def evaluate(x: float) -> float | None:
        point = {b.key: float(x)}
        pid = point_id(point)
        if pid in previous and _same_values(previous[pid], point):
            row = previous[pid]
        else:
            rows_by_id = {}
            tasks = _tasks(source, [point], out_dir, overrides, max_iterations, opts, resume, rows_by_id)
            for task, r in backend.run(tasks):
                rows_by_id[task["id"]] = _row(task, r, out_dir)
            row = rows_by_id[pid]
        result.rows.append(row)
        bar.update(1)
        _write_tables(result.rows, result.keys, out_dir)
        f = _residual(row, b)
        bar.set_postfix({b.key.rsplit(".", 1)[-1]: x, "residual": f}, refresh=False)
        return f

    info = {"key": b.key, "metric": b.metric, "value": b.value, "tol": b.tol, "found": None, "converged": False,
            "bracket": [b.lo, b.hi], "runs": 0, "message": ""}
    try:
        _illinois(evaluate, b, info)
    except KeyboardInterrupt:
        result.interrupted = True
        info["message"] = "interrupted"
    finally:
        bar.close()
    info["runs"] = len(result.rows)
    result.bisection = info
    result.wall_s = time.perf_counter() - started
    _write_tables(result.rows, result.keys, out_dir, result)
    return result


def _illinois(evaluate, b: Bisection, info: dict) -> None:
    a, c = b.lo, b.hi
    fa, fc = evaluate(a), evaluate(c)
    true_f = {a: fa, c: fc}  # the residuals as measured (Illinois scales the kept end's copy)
    fa0, fc0 = fa, fc
    if fa is None or fc is None:
        info["message"] = f"{b.metric} is not available at {a if fa is None else c}: see the row's error"
        return
    if fa == 0 or fc == 0:
        info.update(found=a if fa == 0 else c, converged=True, bracket=[a, c])
        return
    if (fa > 0) == (fc > 0):
        info["message"] = (f"{b.metric} - {b.value:g} has the same sign at both ends ({fa:.4g} at {a:g}, {fc:.4g} at "
                           f"{c:g}): no crossing is bracketed")
        return
    side = 0
    for _ in range(b.max_runs - 2):
        if abs(c - a) <= b.tol:
            break
        x = _next_x(a, fa, c, fc, b.tol)
        fx = true_f[x] = evaluate(x)
        if fx is None:
            info["message"] = f"{b.metric} is not available at {x!r}: see the row's error"
            return
        if fx == 0:
            a = c = x
            break
        if (fx > 0) == (fc > 0):  # x replaces c; a stays: halve fa so that a moves next time (Illinois)
            c, fc = x, fx
            fa = fa / 2 if side == -1 else fa
            side = -1
        else:
            a, fa = x, fx
            fc = fc / 2 if side == 1 else fc
            side = 1
    lo, hi = sorted((a, c))
    info.update(bracket=[lo, hi], converged=hi - lo <= b.tol)
    flo, fhi = true_f[lo], true_f[hi]
    info["found"] = lo if lo == hi else float(np.clip(lo - flo * (hi - lo) / (fhi - flo), lo, hi))
    if info["converged"] and abs(fhi - flo) > 0.5 * abs(fc0 - fa0):
        info.update(converged=False, message=f"{b.metric} jumps at {info['found']!r} (e.g. an angle wrapping "
                                             "round): a discontinuity, not a crossing")
    if not info["converged"]:
        info["message"] = f"stopped after {b.max_runs} runs with the bracket [{lo!r}, {hi!r}]"


def bisect(design, key: str, lo: float, hi: float, metric: str, value: float = 0.0, *, tol: float = 1e-6,
           max_runs: int = 40, **kwargs) -> SweepResult:
    """Find where ``metric`` crosses ``value`` as ``key`` goes from ``lo`` to ``hi`` (``ctubes sweep --bisect``).

    ``defect_angle_deg`` is compared modulo 360 degrees. Other keyword arguments are those of :func:`run_sweep`.
    The answer is ``result.bisection["found"]``.
    """
    spec = SweepSpec(bisect=Bisection(key, float(lo), float(hi), metric, float(value), float(tol), int(max_runs)))
    return run_sweep(design, spec, kwargs.pop("out", None), **kwargs)


def sweep(design, grid=None, *, random=None, samples=0, seed=0, client=None, out=None, quiet=True,
          as_frame=None, **kwargs):
    """Run a design study and return its rows (a pandas DataFrame when pandas is installed).

    Parameters
    ----------
    design : str or Path
        A design file or a built-in example name.
    grid : dict of str to list, optional
        Key path (as for ``--set``) -> values: the Cartesian product is run. Default: the file's ``[sweep]`` table.
    random : dict of str to (lo, hi), optional
        ``samples`` seeded uniform draws of these keys.
    client : distributed.Client, optional
        Run on this Dask cluster instead of a local process pool.
    out : str or Path, optional
        The sweep folder (default ``./ctubes-sweep/<design name>``).
    as_frame : bool, optional
        Force (True) or refuse (False) a DataFrame; default: one when pandas imports.
    **kwargs
        Those of :func:`run_sweep`: ``workers``, ``overrides``, ``resume``, ``max_iterations``, ``fabrication``...

    Returns
    -------
    pandas.DataFrame or list of dict
        One row per design: the swept values, status, error, iterations, time, objective, closure error,
        defect angle, self-intersections, strips, segments, sheets, material use and run folder.
    """
    if grid is None and random is None:
        _, spec = load_sweep_design(design, kwargs.get("overrides", ()))
        if spec is None:
            raise InvalidInputError("sweep: give grid= or random=, or a design file with a [sweep] table")
    else:
        spec = SweepSpec(grid=dict(grid or {}), random=dict(random or {}), samples=samples, seed=seed)
    result = run_sweep(design, spec, out, client=client, quiet=quiet, **kwargs)
    if as_frame is False:
        return result.rows
    try:
        import pandas as pd
    except ImportError:
        if as_frame:
            raise
        return result.rows
    return pd.DataFrame(result.rows)
