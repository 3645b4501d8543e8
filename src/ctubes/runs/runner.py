"""The one run loop of every kind of design: stages in order, progress saved after each, then the outputs.

A kind of design (a single tube, possibly with a line-network generatrix or a cone-net, see
:mod:`ctubes.runs.pipeline`; a tube network, see :mod:`ctubes.runs.network`) is a :class:`RunKind`:
it knows its stages, how to optimize one, how to save and restore its state and which files it
writes. :func:`run_kind` does the rest the same way for all of them: ``--resume`` from
``progress.json`` and the stage checkpoints, the lock file after every stage, the
:class:`ctubes.runs.outcome.RunOutcome` and its exit code.
"""

from __future__ import annotations

import json
import shlex
import shutil
import time
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ctubes.errors import CTubeError, DesignError
from ctubes.io.atomic import atomic_write_text
from ctubes.runs.folder import (
    EXIT_ENVIRONMENT,
    RunFolderError,
    default_out_dir,
    finished_run,
    run_folder,
    write_staged,
)
from ctubes.runs.outcome import (
    EXIT_INTERRUPTED,
    EXIT_OPTIMIZATION,
    STATUSES,
    RunOutcome,
    _Log,
    exit_code,
    worst_status,
    write_json,
)

__all__ = ["RunKind", "export_kind", "optimize_stages", "read_record", "resume_command", "run_kind", "stage_line"]


class RunKind(Protocol):
    """What :func:`run_kind` needs to know about one kind of design.

    Attributes
    ----------
    name, source : str
        The design's name (``progress.json`` is tied to it) and where it was read from (for messages).
    stages : list of ctubes.optimize.Stage
    state_key : str
        Key of the state in ``progress.json`` (``params`` for a tube, ``state`` for a network).
    writes_outputs_when_interrupted : bool
        An interrupted run still writes every output of its best state (a network) or only its
        progress and lock file (a tube, so that Ctrl-C returns at once).
    keeps_progress_when_done : bool
        ``progress.json`` stays in a finished run folder (a network) or is removed (a tube).
    """

    name: str
    source: str
    stages: list
    state_key: str
    writes_outputs_when_interrupted: bool
    keeps_progress_when_done: bool

    def initial(self) -> Any:
        """The state the first stage starts from (a saved ``[state]`` if the design has one); checks it."""

    def state_from_dict(self, data: dict) -> Any:
        """A state from its ``to_dict()``."""

    def lock_text(self, state) -> str | None:
        """``design.lock.toml`` with ``state`` (None when the design has no document to lock)."""

    def optimize(self, stage, state, checkpoint: Path, *, resume: bool, quiet: bool):
        """One stage from ``state``: a :class:`ctubes.optimize.OptimizeResult`."""

    def check_export(self, lock: Path) -> None:
        """Raise :class:`ctubes.errors.DesignError` when ``lock`` cannot be re-exported."""

    def record(self, n: int, stage, result) -> dict:
        """Stage ``n``'s entry in ``result.json`` (and ``progress.json``)."""

    def stage_line(self, n: int, stage) -> str:
        """Log line before stage ``n`` (0-based)."""

    def done_line(self, n: int, stage, result) -> str:
        """Log line after stage ``n``."""

    def write_outputs(self, state, records: list, out_dir: Path, *, log, status: str, message: str,
                      started: float | None, optimization_s: float, render_size, fabrication: bool,
                      exporting: bool) -> dict:
        """Every output file of ``state``; returns the content of ``result.json``."""


def stage_line(n: int, total: int, stage) -> str:
    """The log line before stage ``n`` (0-based) of ``total``: its variables, terms and iteration limit."""
    return (f"stage {n + 1}/{total} {stage.name!r}: variables {', '.join(stage.variables)}; terms "
            f"{', '.join(t.name for t in stage.terms)}; at most {stage.max_iterations} iterations")


def _save_progress(kind: RunKind, out_dir: Path, state, records: list, lock_state=None) -> None:
    """``progress.json`` (for ``--resume``) and the lock file with the state so far."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "progress.json", {"design": kind.name, "stages_total": len(kind.stages), "stages": records,
                                           kind.state_key: state.to_dict()})
    text = kind.lock_text(state if lock_state is None else lock_state)
    if text is not None:
        atomic_write_text(out_dir / "design.lock.toml", text)


def _restore(kind: RunKind, out_dir: Path, state, log) -> tuple[Any, list]:
    """The state and records saved in ``progress.json`` when it belongs to this design, else the start."""
    path = out_dir / "progress.json"
    if not path.is_file():
        return state, []
    again = (f"delete it, or run without --resume to start from the beginning (`ctubes run {kind.source} --out "
             f"{out_dir}`)")
    saved = read_record(path, again)
    if saved.get("design") != kind.name or saved.get("stages_total") != len(kind.stages):
        log(f"{path} belongs to another design or stage list: running from the start")
        return state, []
    try:
        records = list(saved["stages"])
        restored = kind.state_from_dict(saved[kind.state_key])
    except (CTubeError, KeyError, TypeError, ValueError) as exc:
        raise DesignError(str(path), [(kind.state_key, f"broken saved state ({exc}); {again}")]) from None
    log(f"resuming {kind.name}: {len(records)} of {len(kind.stages)} stage(s) already done")
    return restored, records


def resume_command(kind: RunKind, out_dir: Path) -> str:
    """The ``ctubes run ... --resume`` that continues this run: the same design, ``--set`` edits and cap."""
    words = ["ctubes", "run", str(kind.source)]
    for item in getattr(kind, "overrides", None) or ():
        words += ["--set", str(item)]
    if (cap := getattr(kind, "max_iterations", None)) is not None:
        words += ["--max-iterations", str(cap)]
    return shlex.join([*words, "--out", str(out_dir), "--resume"])


def _interrupted(kind: RunKind, out_dir: Path, n: int, ckpt: Path) -> str:
    return f"interrupted in stage {n + 1}; checkpoint kept in {ckpt}; continue with `{resume_command(kind, out_dir)}`"


def optimize_stages(kind: RunKind, out_dir: Path, *, resume: bool = False, quiet: bool = False, log=None):
    """Run the stages in order, each from the previous one's best state, saving the state after each one.

    Returns
    -------
    state : TubeParams or NetworkState
        The last good state (the best one of an interrupted stage).
    records : list of dict
        One per stage that ran (or was restored from ``progress.json``).
    status : str
        ``ok``, ``stalled``, ``max_iterations`` (the worst stage), ``failed`` or ``interrupted``.
    message : str
    """
    log = log or _Log(quiet)
    state, records = kind.initial(), []
    if resume:
        state, records = _restore(kind, out_dir, state, log)
    if not kind.stages:
        return state, records, "ok", "no optimization stages: the initial tube is the result"
    for n in range(len(records), len(kind.stages)):
        stage = kind.stages[n]
        ckpt = out_dir / "checkpoint" / f"stage-{n + 1}.json"
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        log(kind.stage_line(n, stage))
        if resume and ckpt.is_file():  # a broken checkpoint is bad input (exit 2), not a failed stage
            read_record(ckpt, f"delete it to run stage {n + 1} again from its start (the stages before it are kept)")
        try:
            res = kind.optimize(stage, state, ckpt, resume=resume and ckpt.is_file(), quiet=quiet)
        except KeyboardInterrupt:
            _save_progress(kind, out_dir, state, records)
            return state, records, "interrupted", _interrupted(kind, out_dir, n, ckpt)
        except CTubeError as exc:
            _save_progress(kind, out_dir, state, records)
            return state, records, "failed", (f"stage {n + 1} ({stage.name}) failed: {exc}; last good state "
                                              f"saved in {out_dir / 'design.lock.toml'}")
        records.append(kind.record(n, stage, res))
        if res.status == "interrupted":
            # progress.json keeps the stage's start (the checkpoint is tied to it); the lock file its best state
            _save_progress(kind, out_dir, state, records[:-1], lock_state=res.params)
            return res.params, records, "interrupted", _interrupted(kind, out_dir, n, ckpt)
        if res.status == "failed" or not np.isfinite(res.objective):
            if np.isfinite(res.objective) and res.params is not None:
                state = res.params  # the optimizer keeps its best finite state: that is the last good one
            _save_progress(kind, out_dir, state, records[:-1])
            return state, records, "failed", (f"stage {n + 1} ({stage.name}) failed: {res.message}; last good "
                                              f"state saved in {out_dir / 'design.lock.toml'}")
        state = res.params
        _save_progress(kind, out_dir, state, records)
        if res.status == "stalled":  # a usable minimum the line search could not improve: keep going, but say so
            log(f"warning: stage {n + 1} ({stage.name}) stalled: {res.message}")
        log(kind.done_line(n, stage, res))
    status = worst_status(*(r.get("status", "ok") for r in records))
    return state, records, status, ("" if status == "ok" else f"a stage ended {status}: {STATUSES[status][1]}")


def run_kind(kind: RunKind, out=None, *, resume: bool = False, quiet: bool = False, stream=None,
             render_size=(900, 700), fabrication: bool = True) -> RunOutcome:
    """Optimize every stage of a design of any kind and write its outputs.

    Parameters
    ----------
    kind : RunKind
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
        Exit code 0 (ok), 3 (a stage failed), 130 (interrupted) or 74 (:data:`ctubes.runs.folder.EXIT_ENVIRONMENT`:
        the folder is read-only, a file, on a full disk or in use by another run; nothing of an earlier run in it
        is lost).

    Raises
    ------
    CTubeError
        Bad input found before any optimization (including a degenerate initial construction).
    """
    started = time.perf_counter()
    log = _Log(quiet, stream)
    out_dir = default_out_dir(kind, out)
    kind.initial()  # bad input (a degenerate initial construction too) fails before any work
    try:
        with run_folder(out_dir):  # one run per folder; a write that fails is the environment's fault
            if resume and (done := finished_run(out_dir, kind.name)) is not None:
                msg = f"{out_dir} holds a finished run of {kind.name!r}: nothing to resume (run without --resume " \
                      "to compute it again)"
                log(msg)
                code = exit_code(done["status"]) if done["status"] in STATUSES else EXIT_OPTIMIZATION
                return RunOutcome(done["status"], code, out_dir, done, msg)
            return _run_in_folder(kind, out_dir, started, log, resume=resume, quiet=quiet, render_size=render_size,
                                  fabrication=fabrication)
    except RunFolderError as exc:
        return RunOutcome("environment", EXIT_ENVIRONMENT, out_dir, {}, str(exc))


def _run_in_folder(kind: RunKind, out_dir: Path, started: float, log, *, resume, quiet, render_size,
                   fabrication) -> RunOutcome:
    """:func:`run_kind` in its locked folder: the stages, then the outputs staged and moved in at once."""
    state, records, status, message = optimize_stages(kind, out_dir, resume=resume, quiet=quiet, log=log)
    if status == "interrupted" and not kind.writes_outputs_when_interrupted:
        return RunOutcome("interrupted", EXIT_INTERRUPTED, out_dir, {}, message)
    if message and status == "ok":
        log(message)
    try:
        result = write_staged(out_dir, lambda folder: kind.write_outputs(
            state, records, folder, log=log, status=status, message=message, started=started,
            optimization_s=time.perf_counter() - started, render_size=render_size, fabrication=fabrication,
            exporting=False))
    except CTubeError as exc:
        msg = f"the optimized tube could not be built: {exc}; last state saved in {out_dir / 'design.lock.toml'}"
        return RunOutcome("failed", EXIT_OPTIMIZATION, out_dir, {}, msg)
    if status in ("failed", "interrupted"):
        code = EXIT_INTERRUPTED if status == "interrupted" else EXIT_OPTIMIZATION
        return RunOutcome(status, code, out_dir, result, message)
    if not kind.keeps_progress_when_done:
        (out_dir / "progress.json").unlink(missing_ok=True)
    shutil.rmtree(out_dir / "checkpoint", ignore_errors=True)  # finished: nothing to resume
    status = result.get("status", status)  # writing the outputs may find self-intersections or a failed file
    return RunOutcome(status, exit_code(status), out_dir, result, result.get("message", message))


def export_kind(kind: RunKind, lock: Path, out=None, *, quiet: bool = False, stream=None,
                message: str = "re-exported without optimizing") -> RunOutcome:
    """Write the outputs of a lock file's state again (``ctubes export``), keeping the run's stage records."""
    kind.check_export(lock)
    out_dir = Path(out) if out is not None else lock.parent
    try:
        with run_folder(out_dir):
            return _export_in_folder(kind, lock, out_dir, quiet=quiet, stream=stream, message=message)
    except RunFolderError as exc:
        return RunOutcome("environment", EXIT_ENVIRONMENT, out_dir, {}, str(exc))


def _export_in_folder(kind: RunKind, lock: Path, out_dir: Path, *, quiet, stream, message) -> RunOutcome:
    old = {}
    if (lock.parent / "result.json").is_file():
        old = read_record(lock.parent / "result.json", "export again from the lock file alone: `ctubes export "
                          f"{lock}` after deleting it")
    records = old.get("stages", []) if old.get("design") == kind.name else []
    state = kind.initial()
    result = write_staged(out_dir, lambda folder: kind.write_outputs(
        state, records, folder, log=_Log(quiet, stream), status="ok", message=message, started=None,
        optimization_s=0.0, render_size=(900, 700), fabrication=True, exporting=True))
    status = result.get("status", "ok")
    return RunOutcome(status, exit_code(status), out_dir, result,
                      "re-exported" if status == "ok" else result.get("message", status))


def read_record(path: Path, restart: str) -> dict:
    """A JSON record of a run folder (``progress.json``, ``result.json``); a broken one is a :class:`DesignError`.

    ``restart`` tells the user how to start again without it.
    """
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise DesignError(str(path), [("", f"is not a readable JSON record of a run ({type(exc).__name__}: "
                                           f"{exc}); {restart}")]) from None
    if not isinstance(data, dict):
        raise DesignError(str(path), [("", f"expected a JSON object, got {type(data).__name__}; {restart}")])
    return data
