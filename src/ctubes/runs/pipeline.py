"""The run pipeline: optimize a design's stages, then write every output into a run folder.

``run_design`` does the work and returns a :class:`RunOutcome`; the ``ctubes`` command
turns its status into an exit code. Every file is written atomically. After each stage
the state reached so far is saved (``progress.json`` and ``design.lock.toml``), so a
failure or an interruption never loses what was computed.

Run folder::

    tube.obj  render.png  render_initial.png  history.png  result.json  design.lock.toml
    report.html  strips_flat.obj  strips.svg  strips.dxf  strips.pdf  strips.png  supports.obj
    progress.json  checkpoint/stage-<n>.json
    and, as the design asks: folding.gif  folding/frame_<k>.png  smooth.obj  supports_second.obj
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np

from ctubes.design import build
from ctubes.design.features import is_line_network
from ctubes.design.lock import lock_text
from ctubes.errors import CTubeError
from ctubes.io.atomic import atomic_write_text
from ctubes.io.mesh import write_obj
from ctubes.runs.outcome import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_OPTIMIZATION,
    RunOutcome,
    _jsonable,
    _Log,
    default_out_dir,
    write_json,
)


def _stage_record(stage_spec: dict, res) -> dict:
    return {
        "name": stage_spec["name"],
        "variables": list(stage_spec["variables"]),
        "terms": {k: float(v) for k, v in (res.terms or {}).items()},
        "weights": {t["name"]: float(t["weight"]) for t in stage_spec["terms"]},
        "objective": float(res.objective),
        "iterations": int(res.iterations),
        "evaluations": int(res.evaluations),
        "compile_s": float(res.compile_s),
        "time_s": float(res.time_s),
        "status": res.status,
        "message": res.message,
        "history": [_jsonable(h) for h in (res.history or [])],
    }


def _optimizer():
    try:
        from ctubes.optimize import optimize
    except ImportError:
        return None
    return optimize


def optimize_stages(design, out_dir: Path, *, resume: bool = False, quiet: bool = False, log=None):
    """Run the design's stages in order, saving the state after each one.

    Returns
    -------
    params : TubeParams
        The last good state.
    records : list of dict
        One per stage that ran (or was restored from ``progress.json``).
    status : str
        ``ok``, ``failed`` or ``interrupted``.
    message : str
    """
    log = log or _Log(quiet)
    params = build.tube_params(design)
    records: list[dict] = []
    progress_path = out_dir / "progress.json"
    done = 0
    if resume and progress_path.is_file():
        from ctubes.optimize.params import TubeParams
        saved = json.loads(progress_path.read_text())
        if saved.get("design") == design.name and saved.get("stages_total") == len(design.stages):
            records = saved["stages"]
            done = len(records)
            params = TubeParams.from_dict(saved["params"])
            log(f"resuming {design.name}: {done} of {len(design.stages)} stage(s) already done")
    if not design.stages:
        return params, records, "ok", "no optimization stages: the initial tube is the result"
    optimize = _optimizer()
    if optimize is None:
        return params, records, "ok", "ctubes.optimize is not available: the initial tube is the result"
    stage_objs = build.stages(design)
    for n in range(done, len(stage_objs)):
        spec, stage = design.stages[n], stage_objs[n]
        ckpt = out_dir / "checkpoint" / f"stage-{n + 1}.json"
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        log(f"stage {n + 1}/{len(stage_objs)} {stage.name!r}: variables {', '.join(stage.variables)}; terms "
            f"{', '.join(t.name for t in stage.terms)}; at most {stage.max_iterations} iterations")
        try:
            res = optimize(params, stage, progress=not quiet, checkpoint_path=ckpt,
                           resume=resume and ckpt.is_file())
        except KeyboardInterrupt:
            _save_progress(design, out_dir, params, records)
            return params, records, "interrupted", _interrupted(design, out_dir, n, ckpt)
        except CTubeError as exc:
            _save_progress(design, out_dir, params, records)
            return params, records, "failed", f"stage {n + 1} ({stage.name}) failed: {exc}; last good state " \
                                              f"saved in {out_dir / 'design.lock.toml'}"
        record = _stage_record(spec, res)
        records.append(record)
        if res.status == "interrupted":
            # progress.json keeps the stage's start (the checkpoint is tied to it); the lock file its best state
            _save_progress(design, out_dir, params, records[:-1], lock_params=res.params)
            return res.params, records, "interrupted", _interrupted(design, out_dir, n, ckpt)
        if res.status == "failed" or not np.isfinite(res.objective):
            if np.isfinite(res.objective) and res.params is not None:
                params = res.params  # the optimizer keeps its best finite state: that is the last good one
            _save_progress(design, out_dir, params, records[:-1])
            return params, records, "failed", (f"stage {n + 1} ({stage.name}) failed: {res.message}; last good "
                                               f"state saved in {out_dir / 'design.lock.toml'}")
        params = res.params
        _save_progress(design, out_dir, params, records)
        if res.status == "stalled":  # a usable minimum the line search could not improve: keep going, but say so
            log(f"warning: stage {n + 1} ({stage.name}) stalled: {res.message}")
        log(f"stage {n + 1} {res.status} after {res.iterations} iterations, objective {res.objective:.6g} "
            f"({res.time_s:.1f} s)")
    return params, records, "ok", ""


def _interrupted(design, out_dir: Path, n: int, ckpt: Path) -> str:
    return (f"interrupted in stage {n + 1}; checkpoint kept in {ckpt}; continue with "
            f"`ctubes run {design.source} --out {out_dir} --resume`")


def _save_progress(design, out_dir: Path, params, records, lock_params=None) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "progress.json", {"design": design.name, "stages_total": len(design.stages),
                                           "stages": records, "params": params.to_dict()})
    atomic_write_text(out_dir / "design.lock.toml", lock_text(design, params if lock_params is None
                                                              else lock_params))


def tube_metrics(tube) -> dict:
    """The metrics result.json reports for a tube."""
    m = tube.metrics()
    out = {
        "max_quad_nonplanarity": float(m["max_quad_nonplanarity"]),
        "min_gluing_edge_length": float(m["min_gluing_edge_length"]),
        "strips": int(m["strips"]),
        "M": int(m["M"]),
        "N": int(m["N"]),
        "closure_error": None,
        "defect_angle_deg": None,
    }
    try:
        from ctubes.core.intersections import self_intersections
        out["self_intersections"] = len(self_intersections(tube))
    except ImportError:
        out["self_intersections"] = None
    if tube.closed_directrix:
        out["closure_error"] = float(m["closure_error"])
        out["closure_shift"] = int(m["best_shift"])
        out["defect_angle_deg"] = float(m["defect_angle_deg"])
    return out


def write_outputs(design, params, records, out_dir: Path, *, log, status: str = "ok", message: str = "",
                  fabrication=True, initial_params=None, started=None, render_size=(900, 700)) -> dict:
    """Write every output file of a run; return the result dict (also written to ``result.json``)."""
    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    files: dict[str, str] = {}
    notes: list[str] = []
    from ctubes.runs import features

    tube = features.main_tube(design, params)
    network = is_line_network(design)
    if network:
        from ctubes.variants.line_network import write_network_obj
        write_network_obj(out_dir / "tube.obj", tube, directrix=True)
    else:
        write_obj(out_dir / "tube.obj", tube, directrix=True)
    files["tube"] = "tube.obj"
    atomic_write_text(out_dir / "design.lock.toml", lock_text(design, params))
    files["lock"] = "design.lock.toml"

    try:
        from ctubes.viz.render import render_tube
    except ImportError:
        render_tube = None
        notes.append("render.png skipped: ctubes.viz.render is not available")
    if render_tube is not None:
        try:
            render_tube(tube, out_dir / "render.png", size=render_size)
            files["render"] = "render.png"
            if initial_params is not None and records:
                render_tube(features.main_tube(design, initial_params), out_dir / "render_initial.png",
                            size=render_size)
                files["render_initial"] = "render_initial.png"
        except Exception as exc:  # noqa: BLE001  (an optional picture must not lose the run)
            notes.append(f"render.png skipped: {type(exc).__name__}: {exc}")

    metrics = features.network_metrics(tube) if network else tube_metrics(tube)
    fab_summary = {"segments": None, "sheets": None}
    if fabrication and design.doc["fabrication"]["enabled"]:  # a line network (Fig. 20) too
        if metrics.get("self_intersections"):
            warning = (f"the tube has {metrics['self_intersections']} pairs of intersecting quads "
                       "(ctubes.core.intersections): check the design before cutting")
            notes.append(f"fabrication: {warning}")
            log(f"warning: {warning}")
        fab_summary = _fabricate(design, tube, out_dir, files, notes, log)

    from ctubes.runs.report import view_iframe, write_history_plot, write_report
    if records:
        try:
            write_history_plot(records, out_dir / "history.png")
            files["history"] = "history.png"
        except Exception as exc:  # noqa: BLE001
            notes.append(f"history.png skipped: {type(exc).__name__}: {exc}")

    extra = features.write_features(design, params, tube, out_dir, files, notes, log)
    objective = records[-1]["objective"] if records else None
    result = {
        "design": design.name,
        "title": design.doc["design"]["title"],
        "figure": design.doc["design"]["figure"],
        "source": design.source,
        "status": status,
        "message": message,
        "stages": records,
        "objective": objective,
        **metrics,
        "segments": fab_summary.get("segments"),
        "sheets": fab_summary.get("sheets"),
        "fabrication": fab_summary,
        **extra,
        "params": params.to_dict(),
        "notes": notes,
        "files": files,
        "output_time_s": time.perf_counter() - t0,
        "total_time_s": None if started is None else time.perf_counter() - started,
    }
    files["result"] = "result.json"
    files["report"] = "report.html"
    write_report(result, out_dir / "report.html", view=view_iframe(tube, title=design.name))
    write_json(out_dir / "result.json", result)
    return result


def _fabricate(design, tube, out_dir, files, notes, log) -> dict:
    try:
        from ctubes.fabrication import fabricate
    except ImportError:
        notes.append("fabrication files skipped: ctubes.fabrication is not available")
        return {"segments": None, "sheets": None}
    try:
        res = fabricate(tube, build.fabrication_options(design.doc), out_dir)
    except NotImplementedError as exc:
        notes.append(f"fabrication files skipped: {exc}")
        return {"segments": None, "sheets": None}
    except Exception as exc:  # noqa: BLE001  (the tube and its state are written already; say what failed)
        notes.append(f"fabrication failed: {type(exc).__name__}: {exc}")
        log(f"warning: fabrication failed: {type(exc).__name__}: {exc}")
        return {"segments": None, "sheets": None}
    summary = res.to_dict()
    for kind, path in summary.pop("files").items():
        p = Path(path)
        files[kind] = str(p.relative_to(out_dir.resolve()) if p.is_absolute() and p.is_relative_to(
            out_dir.resolve()) else (p.name if p.parent.resolve() == out_dir.resolve() else p))
    for w in res.warnings:
        notes.append(f"fabrication: {w}")
    return summary


def run_design(design, out=None, *, resume: bool = False, quiet: bool = False, stream=None,
               render_size=(900, 700), fabrication: bool = True) -> RunOutcome:
    """Optimize every stage of ``design`` and write the outputs.

    Parameters
    ----------
    design : ctubes.design.Design
    out : str or Path, optional
        Run folder; default ``./ctubes-out/<design name>``.
    resume : bool
        Continue from ``progress.json`` and the interrupted stage's checkpoint.
    quiet : bool
        No progress output.
    render_size : (int, int)
        Pixels of ``render.png`` and ``render_initial.png``.
    fabrication : bool
        False skips the fabrication files whatever the design says.

    Returns
    -------
    RunOutcome

    Raises
    ------
    CTubeError
        Bad input found before any optimization (including a degenerate initial construction).
    """
    started = time.perf_counter()
    log = _Log(quiet, stream)
    out_dir = default_out_dir(design, out)
    initial = build.tube_params(design)
    initial.tube()  # a degenerate initial construction is bad input: fail before any work
    out_dir.mkdir(parents=True, exist_ok=True)
    params, records, status, message = optimize_stages(design, out_dir, resume=resume, quiet=quiet, log=log)
    if status == "interrupted":
        return RunOutcome("interrupted", EXIT_INTERRUPTED, out_dir, {}, message)
    if message and status == "ok":
        log(message)
    try:
        result = write_outputs(design, params, records, out_dir, log=log, status=status, message=message,
                               initial_params=build.tube_params(design, initial=True), started=started,
                               render_size=render_size, fabrication=fabrication)
    except CTubeError as exc:
        msg = f"the optimized tube could not be built: {exc}; last state saved in {out_dir / 'design.lock.toml'}"
        return RunOutcome("failed", EXIT_OPTIMIZATION, out_dir, {}, msg)
    if status == "failed":
        return RunOutcome("failed", EXIT_OPTIMIZATION, out_dir, result, message)
    (out_dir / "progress.json").unlink(missing_ok=True)
    shutil.rmtree(out_dir / "checkpoint", ignore_errors=True)  # finished: nothing to resume
    return RunOutcome("ok", EXIT_OK, out_dir, result, message)


def export_result(result_path, out=None, overrides=None, quiet: bool = False) -> RunOutcome:
    """Re-export a saved run (its ``design.lock.toml``) with other fabrication options, without optimizing.

    Parameters
    ----------
    result_path : str or Path
        A run folder, its ``result.json`` or its ``design.lock.toml``.
    out : str or Path, optional
        Where to write; default the run folder itself.
    overrides : list of str
        ``KEY.PATH=VALUE`` edits, typically ``fabrication.*`` and ``units.*``.
    """
    from ctubes.design import load_design
    from ctubes.design.schema import DesignError

    p = Path(result_path)
    lock = p / "design.lock.toml" if p.is_dir() else (p.parent / "design.lock.toml" if p.name == "result.json"
                                                      else p)
    if not lock.is_file():
        raise DesignError(str(result_path), [("", "no design.lock.toml found: expected a run folder, its "
                                                  "result.json or a lock file")])
    from ctubes.design.network import is_network_design

    if is_network_design(lock):
        from ctubes.runs.network import export_network

        return export_network(lock, out, overrides=overrides, quiet=quiet)
    design = load_design(lock, overrides=overrides)
    out_dir = Path(out) if out is not None else lock.parent
    old = {}
    if (lock.parent / "result.json").is_file():
        old = json.loads((lock.parent / "result.json").read_text())
    params = build.tube_params(design)
    records = old.get("stages", []) if old.get("design") == design.name else []
    result = write_outputs(design, params, records, out_dir, log=_Log(quiet), status="ok",
                           message="re-exported without optimizing", initial_params=None)
    return RunOutcome("ok", EXIT_OK, out_dir, result, "re-exported")
