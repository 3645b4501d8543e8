"""The run pipeline: optimize a design's stages, then write every output into a run folder.

``run_design`` does the work and returns a :class:`RunOutcome`; the ``ctubes`` command
turns its status into an exit code. Every file is written atomically. After each stage
the state reached so far is saved (``progress.json`` and ``design.lock.toml``), so a
failure or an interruption never loses what was computed.

Every kind of design goes through the one loop of :mod:`ctubes.runs.runner`: :class:`TubeRun` here
(a single C-tube, also with a line-network generatrix or as a cone-net), :class:`ctubes.runs.network.NetworkRun`
for a tube network. :func:`load_run` picks the kind of a design file.

Run folder::

    tube.obj  render.png  render_initial.png  history.png  result.json  design.lock.toml
    report.html  strips_flat.obj  strips.svg  strips.dxf  strips.pdf  strips.png  supports.obj
    progress.json  checkpoint/stage-<n>.json
    and, as the design asks: folding.gif  folding/frame_<k>.png  smooth.obj  supports_second.obj
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path

from PIL import Image

from ctubes.core.intersections import self_intersections
from ctubes.core.metrics import narrowest_strip
from ctubes.design import build, load_design
from ctubes.design.build import fabrication_options_for
from ctubes.design.features import is_line_network
from ctubes.design.lock import lock_text
from ctubes.design.network import is_network_design
from ctubes.design.preflight import preflight
from ctubes.design.schema import DesignError
from ctubes.fabrication import fabricate, resolve_scale
from ctubes.fabrication.cad import CAD_FORMATS
from ctubes.io.atomic import atomic_write_text
from ctubes.io.mesh import write_obj
from ctubes.optimize import optimize
from ctubes.optimize.params import TubeParams
from ctubes.runs import features
from ctubes.runs.network import NetworkRun
from ctubes.runs.outcome import (
    RunOutcome,
    _jsonable,
    worst_status,
    write_json,
)
from ctubes.runs.report import view_iframe, write_history_plot, write_report
from ctubes.runs.runner import export_kind, optimize_stages, run_kind, stage_line
from ctubes.runs.sidecar import take
from ctubes.variants.line_network import write_network_obj
from ctubes.viz.render import render_tube

__all__ = ["TubeRun", "export_result", "load_run", "optimize_stages", "run_design", "tube_metrics", "write_outputs"]


def _stage_record(stage_spec, res) -> dict:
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
    """:func:`ctubes.optimize.optimize`, looked up at run time (tests stand in for it)."""
    return optimize


class TubeRun:
    """A single-tube design as a :class:`ctubes.runs.runner.RunKind` (line-network generatrices and cone-nets too).

    Parameters
    ----------
    design : ctubes.design.Design
    """

    state_key = "params"
    writes_outputs_when_interrupted = False  # Ctrl-C returns at once: progress, lock file and checkpoint are kept
    keeps_progress_when_done = False

    def __init__(self, design):
        self.design = design
        self.name, self.source = design.name, design.source
        self.preflight = preflight(design)  # what would fail the run is refused now, with exit 2
        self.stages = build.stages(design) if design.stages else []

    def initial(self):
        params = build.tube_params(self.design)
        params.tube()  # a degenerate initial construction is bad input
        return params

    def state_from_dict(self, data: dict):

        return TubeParams.from_dict(data)

    def lock_text(self, state) -> str:
        return lock_text(self.design, state)

    def optimize(self, stage, state, checkpoint: Path, *, resume: bool, quiet: bool):
        return _optimizer()(state, stage, progress=not quiet, checkpoint_path=checkpoint, resume=resume)

    def check_export(self, lock: Path) -> None:
        """Any lock file re-exports: its ``[state]`` (or the initial tube)."""

    def record(self, n: int, stage, result) -> dict:
        return _stage_record(self.design.stages[n], result)

    def stage_line(self, n: int, stage) -> str:
        return stage_line(n, len(self.stages), stage)

    def done_line(self, n: int, stage, result) -> str:
        return (f"stage {n + 1} {result.status} after {result.iterations} iterations, objective "
                f"{result.objective:.6g} ({result.time_s:.1f} s)")

    def write_outputs(self, state, records, out_dir: Path, *, log, status, message, started, optimization_s,
                      render_size, fabrication, exporting) -> dict:
        initial = None if exporting else build.tube_params(self.design, initial=True)
        return write_outputs(self.design, state, records, out_dir, log=log, status=status, message=message,
                             fabrication=fabrication, initial_params=initial, started=started,
                             render_size=render_size)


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
    out["self_intersections"] = len(self_intersections(tube))
    if tube.closed_directrix:
        out["closure_error"] = float(m["closure_error"])
        out["closure_shift"] = int(m["best_shift"])
        out["defect_angle_deg"] = float(m["defect_angle_deg"])
    return out


def write_outputs(design, params, records, out_dir: Path, *, log, status: str = "ok", message: str = "",
                  fabrication=True, initial_params=None, started=None, render_size=(900, 700),
                  sidecar=None) -> dict:
    """Write every output file of a run; return the result dict (also written to ``result.json``).

    ``sidecar`` (a :class:`ctubes.runs.sidecar.Sidecar`) writes the sheet files and ``history.png`` in a second
    process; None takes one (:func:`ctubes.runs.sidecar.take`), False writes everything here.
    """
    t0 = time.perf_counter()
    fabricating = fabrication and design.doc["fabrication"]["enabled"]
    side = sidecar or (take() if sidecar is None and (records or fabricating) else None)
    try:
        return _write_outputs(design, params, records, out_dir, log, status, message, fabrication, initial_params,
                              started, render_size, side, t0)
    finally:
        if side is not None:
            side.close()


def _write_outputs(design, params, records, out_dir: Path, log, status, message, fabrication, initial_params,
                   started, render_size, side, t0) -> dict:
    out_dir.mkdir(parents=True, exist_ok=True)
    files: dict[str, str] = {}
    notes: list[str] = []

    tube = features.main_tube(design, params)
    network = is_line_network(design)
    if network:
        write_network_obj(out_dir / "tube.obj", tube, directrix=True)
    else:
        write_obj(out_dir / "tube.obj", tube, directrix=True)
    files["tube"] = "tube.obj"
    atomic_write_text(out_dir / "design.lock.toml", lock_text(design, params))
    files["lock"] = "design.lock.toml"

    # The metrics (numpy and scipy: the self-intersection test) and the renders are computed on a second thread
    # while this one lays out and writes the strip files: nesting (spyrrow), numpy, Pillow and zlib let go of the
    # GIL, so on two cores they overlap. That thread imports nothing (two threads importing matplotlib at once can
    # find it half initialized): Pillow's file formats are loaded here first.
    Image.preinit()
    if side is not None and records:
        side.submit([("history", "history", (records, out_dir / "history.png"), {})])
    pictures: dict = {"files": {}, "notes": []}
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="ctubes-renders") as pool:
        measuring = pool.submit(features.network_metrics if network else tube_metrics, tube)
        drawing = pool.submit(_render, tube, design, initial_params if records else None, out_dir, render_size,
                              pictures["files"], pictures["notes"])
        try:
            status, message, metrics, fab_summary, fab_files = _check_and_fabricate(
                design, params, tube, out_dir, notes, log, status, message, fabrication, side, measuring)
        finally:
            wait([measuring, drawing])  # nothing writes into the folder once this returns, even on an error
        drawing.result()  # an OSError (a full disk) is raised here
    files.update(pictures["files"])  # in the order of the folder listing: renders, then the fabrication files
    if side is not None:
        status, message, fab_summary, history_file, history_note = _collect(side, records, fab_files, fab_summary,
                                                                            notes, log, status, message)
    else:
        history_file, history_note = _history(records, out_dir)
    files.update(fab_files)
    notes[:0] = pictures["notes"]
    if history_file:
        files["history"] = history_file
    if history_note:
        notes.append(history_note)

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


def _render(tube, design, initial_params, out_dir: Path, render_size, files: dict, notes: list) -> None:
    """``render.png`` and, given the initial parameters, ``render_initial.png``; a failure becomes a note."""
    try:
        render_tube(tube, out_dir / "render.png", size=render_size)
        files["render"] = "render.png"
        if initial_params is not None:
            render_tube(features.main_tube(design, initial_params), out_dir / "render_initial.png", size=render_size)
            files["render_initial"] = "render_initial.png"
    except OSError:  # a full disk or a read-only folder: exit 74, not a note
        raise
    except Exception as exc:  # noqa: BLE001  (an optional picture must not lose the run)
        notes.append(f"render.png skipped: {type(exc).__name__}: {exc}")


def _history(records, out_dir: Path) -> tuple[str | None, str | None]:
    """``history.png`` if there are records: ``(file name or None, note or None)``; an OSError is raised."""
    if not records:
        return None, None
    try:
        write_history_plot(records, out_dir / "history.png")
        return "history.png", None
    except OSError:  # a full disk or a read-only folder: exit 74, not a note
        raise
    except Exception as exc:  # noqa: BLE001
        return None, f"history.png skipped: {type(exc).__name__}: {exc}"


def _collect(side, records, fab_files: dict, fab_summary: dict, notes, log, status, message):
    """Wait for the sidecar's files: ``(status, message, fabrication summary, history file, history note)``.

    What failed there counts as it would have here: an OSError is raised (exit 74), a sheet file that failed fails
    the fabrication (no strip file is listed), a history.png that failed is a note.
    """
    answer = side.wait()
    for exc in answer.values():
        if isinstance(exc, OSError):
            raise exc
    history = answer.pop("history", None)
    history_file, history_note = ("history.png", None) if records else (None, None)
    if history is not None:
        history_file, history_note = None, f"history.png skipped: {type(history).__name__}: {history}"
    exc = next((e for e in answer.values() if e is not None), None)
    if exc is not None:
        text = f"fabrication failed: {type(exc).__name__}: {exc}"
        notes.append(text)
        log(f"error: {text}")
        fab_files.clear()
        fab_summary = {"segments": None, "sheets": None, "failed": "fabrication_failed", "message": text}
        status, message = worst_status(status, "fabrication_failed"), text
    return status, message, fab_summary, history_file, history_note


def _check_and_fabricate(design, params, tube, out_dir, notes, log, status, message, fabrication, side, measuring):
    """The tube's metrics (``measuring``, their future; a warning for intersecting quads) and the strip files:
    ``(status, message, metrics, fabrication summary, files)``.

    The strip files are laid out while the metrics are computed: the warning still comes first in ``notes`` and
    counts first in the status, as when the metrics came first.
    """
    fab_summary, files = {"segments": None, "sheets": None}, {}
    first = len(notes)
    if fabrication and design.doc["fabrication"]["enabled"]:  # a line network (Fig. 20) too
        fab_summary = _fabricate(design, tube, out_dir, files, notes, log, params=params, metrics=measuring.result,
                                 sheet_writer=None if side is None else side.submit)
    metrics = measuring.result()
    if metrics.get("self_intersections"):
        warning = (f"the tube has {metrics['self_intersections']} pairs of intersecting quads "
                   "(ctubes.core.intersections): check the design before cutting")
        notes.insert(first, warning)
        log(f"warning: {warning}")
        if worst_status(status, "self_intersecting") == "self_intersecting":
            status, message = "self_intersecting", warning
    if fab_summary.get("failed"):
        status = worst_status(status, fab_summary["failed"])
        message = fab_summary["message"]
    return status, message, metrics, fab_summary, files


def _fabricate(design, tube, out_dir, files, notes, log, *, params, metrics, sheet_writer=None) -> dict:
    """Write the strip files; a failure is ``{"failed": status, "message": ...}`` (no file was asked for in vain).

    ``metrics()`` gives the tube's metrics (for tube.3dm): asked for only if a CAD format is.
    """

    none = {"segments": None, "sheets": None}

    def failed(status, text):
        notes.append(text)
        log(f"error: {text}")
        return {**none, "failed": status, "message": text}

    try:
        options = fabrication_options_for(design, tube)
        width = narrowest_strip(tube) * resolve_scale(tube, options)
    except Exception as exc:  # noqa: BLE001  (the tube and its state are written already; say what failed)
        return failed("fabrication_failed", f"fabrication failed: {type(exc).__name__}: {exc}")
    least = float(design.doc["fabrication"].get("min_strip_width", 0.0))
    if width < least:
        return failed("too_small", f"fabrication refused: the narrowest strip would be {width:.3g} {options.units} "
                                   f"wide, under fabrication.min_strip_width = {least:g} {options.units}; give the "
                                   "design a size ([units] target_length, tube_radius or scale) or lower "
                                   "min_strip_width")
    # the spline, name and metrics go into tube.3dm when fabrication.formats asks for it
    metrics = metrics() if set(options.formats) & set(CAD_FORMATS) else None
    try:
        res = fabricate(tube, options, out_dir, directrix_splines=[(params.control_points, params.closed)],
                        name=design.name, metrics=metrics, sheet_writer=sheet_writer)
    except NotImplementedError as exc:
        return failed("fabrication_failed", f"fabrication files not written: {exc}")
    except OSError:  # a full disk or a read-only folder: exit 74, not a note
        raise
    except Exception as exc:  # noqa: BLE001  (the tube and its state are written already; say what failed)
        return failed("fabrication_failed", f"fabrication failed: {type(exc).__name__}: {exc}")
    summary = res.to_dict()
    for kind, path in summary.pop("files").items():
        p = Path(path)
        files[kind] = str(p.relative_to(out_dir.resolve()) if p.is_absolute() and p.is_relative_to(
            out_dir.resolve()) else (p.name if p.parent.resolve() == out_dir.resolve() else p))
    for w in res.warnings:
        notes.append(f"fabrication: {w}")
    return summary


def load_run(source, overrides=None, max_iterations: int | None = None):
    """The :class:`ctubes.runs.runner.RunKind` of a design file or example name: a tube or a tube network."""

    if is_network_design(source):

        return NetworkRun.load(source, overrides=overrides, max_iterations=max_iterations)

    kind = TubeRun(load_design(source, overrides=overrides, max_iterations=max_iterations))
    kind.overrides, kind.max_iterations = list(overrides or ()), max_iterations  # for the --resume hint
    return kind


def run_design(design, out=None, *, resume: bool = False, quiet: bool = False, stream=None,
               render_size=(900, 700), fabrication: bool = True) -> RunOutcome:
    """Optimize every stage of ``design`` (a :class:`ctubes.design.Design`) and write the outputs.

    The single-tube form of :func:`ctubes.runs.runner.run_kind`: the other parameters, the returned
    :class:`RunOutcome` and its exit codes are the same. Bad input found before any optimization (including
    a degenerate initial construction) raises :class:`ctubes.errors.CTubeError`.
    """
    return run_kind(TubeRun(design), out, resume=resume, quiet=quiet, stream=stream, render_size=render_size,
                    fabrication=fabrication)


def export_result(result_path, out=None, overrides=None, quiet: bool = False) -> RunOutcome:
    """Re-export a saved run (its ``design.lock.toml``) with other fabrication options, without optimizing.

    Parameters
    ----------
    result_path : str or Path
        A run folder, its ``result.json`` or its ``design.lock.toml``.
    out : str or Path, optional
        Where to write; default the run folder itself.
    overrides : list of str
        ``KEY.PATH=VALUE`` edits, typically ``fabrication.*`` and ``units.*`` (``network.fabrication.*``).
    """

    p = Path(result_path)
    lock = p / "design.lock.toml" if p.is_dir() else (p.parent / "design.lock.toml" if p.name == "result.json"
                                                      else p)
    if not lock.is_file():
        raise DesignError(str(result_path), [("", "no design.lock.toml found: expected a run folder, its "
                                                  "result.json or a lock file")])
    return export_kind(load_run(lock, overrides=overrides), lock, out, quiet=quiet)
