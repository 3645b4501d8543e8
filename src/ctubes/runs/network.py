"""Run a network design: the paper's two stages, then every output, written atomically into a folder.

:class:`NetworkRun` is the tube-network kind of :mod:`ctubes.runs.runner`'s one run loop (stages,
``progress.json``, checkpoints, ``--resume``, the outcome and its exit code are shared with single tubes).

Run folder::

    tube.obj          all tubes, one group per strip per tube (tube03_strip_1) and tube03_directrix
    connectors.obj    one group per connector (connector05)
    render.png        tubes (one colour per strip) with the connectors in grey; render_initial.png
    history.png       objective terms over the iterations of both stages
    result.json       per-stage iterations, times and terms; the mismatch at every joint in mm
    strips.svg ...    fabrication files (ctubes.fabrication, every tube on shared sheets)
    design.lock.toml  the design with the variables reached, [network.state] (ctubes export re-exports it)
    progress.json     the stages done and the state after them (ctubes run --resume continues from it); removed
                      when the run is done
    checkpoint/       stage-<n>.json while a stage runs (--resume continues it); removed when the run is done
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

import numpy as np

from ctubes.core.intersections import tube_intersections
from ctubes.core.metrics import narrowest_strip
from ctubes.design.lock import toml_dumps
from ctubes.design.network import load_network_design
from ctubes.design.schema import walk
from ctubes.errors import DesignError, InvalidInputError
from ctubes.fabrication import FabricationOptions, fabricate
from ctubes.io.atomic import atomic_write_text
from ctubes.io.mesh import format_float, tube_mesh
from ctubes.network.connectors import connector_mesh, rotation_matrix
from ctubes.network.problem import NetworkState, initial_state, joint_mismatch, network_tubes
from ctubes.network.solver import optimize_network
from ctubes.network.spec import NetworkSpec
from ctubes.runs.outcome import RunOutcome, _jsonable, worst_status
from ctubes.runs.report import view_iframe, write_history_plot, write_report
from ctubes.runs.runner import export_kind, run_kind, stage_line
from ctubes.viz.render import render_tube

__all__ = ["NetworkRun", "connector_meshes", "export_network", "network_lock_text", "run_network",
           "run_network_design", "write_connectors_obj", "write_network_obj", "write_network_outputs"]


def _fmt(p) -> str:
    return " ".join(format_float(c) for c in p)


def write_network_obj(path, tubes) -> None:
    """All tubes in one OBJ: group ``tube<k>_strip_<s>`` per strip, ``tube<k>_directrix`` polylines."""
    lines = ["# ctubes tube network: one group per developable strip per tube", f"# tubes {len(tubes)}"]
    base = 0
    for k, tube in enumerate(tubes):
        points, faces, groups = tube_mesh(tube)
        lines += ["v " + _fmt(p) for p in points]
        for name, a, b in groups:
            lines.append(f"g tube{k:02d}_{name}")
            lines += ["f " + " ".join(str(base + v + 1) for v in faces[i]) for i in range(a, b)]
        base += len(points)
        lines += ["v " + _fmt(p) for p in tube.directrix]
        lines.append(f"g tube{k:02d}_directrix")
        lines.append("l " + " ".join(str(base + j + 1) for j in range(len(tube.directrix))))
        base += len(tube.directrix)
    atomic_write_text(path, "\n".join(lines) + "\n")


def connector_meshes(spec: NetworkSpec, state: NetworkState) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(points, triangles)`` of every connector placed at the state's positions and rotations."""
    return [connector_mesh(spec.connector, y, rotation_matrix(w) @ r0)
            for y, w, r0 in zip(state.positions, state.rotation_vectors, spec.rotations, strict=True)]


def write_connectors_obj(path, meshes) -> None:
    """Connector meshes in one OBJ, group ``connector<k>`` each."""
    lines = ["# ctubes tube network: rigid connectors", f"# connectors {len(meshes)}"]
    base = 0
    for k, (pts, tris) in enumerate(meshes):
        lines += ["v " + _fmt(p) for p in pts]
        lines.append(f"g connector{k:02d}")
        lines += ["f " + " ".join(str(base + v + 1) for v in t) for t in tris]
        base += len(pts)
    atomic_write_text(path, "\n".join(lines) + "\n")


def _joint_summary(spec, state) -> dict:
    joints = joint_mismatch(spec, state)
    return {"joints": joints, "max_mismatch_mm": max(j["mismatch_mm"] for j in joints),
            "max_end_mismatch_mm": max(j["mismatch_mm"] for j in joints if j["end"] == "end"),
            "max_start_mismatch_mm": max(j["mismatch_mm"] for j in joints if j["end"] == "start")}


def network_lock_text(spec: NetworkSpec, state: NetworkState) -> str:
    """``design.lock.toml`` of a network run: the design as read plus ``[network.state]`` (floats exact)."""


    if spec.doc is None:
        raise InvalidInputError(f"network {spec.name!r} was not read from a design document: "
                                "no lock file can rebuild it")
    doc = copy.deepcopy(spec.doc)
    doc.setdefault("design", {}).setdefault("name", spec.name)
    doc["network"]["state"] = state.to_dict()
    header = (f"# ctubes lock file: the design {spec.name!r} as run, with the variables it reached in\n"
              "# [network.state]. `ctubes export` re-exports it; `ctubes run` on it continues from that state.\n")
    return header + toml_dumps(doc)


class NetworkRun:
    """A tube network (Fig. 21) as a :class:`ctubes.runs.runner.RunKind`.

    Parameters
    ----------
    spec : NetworkSpec
    source : str
        Where the design was read from (for the ``--resume`` hint).
    stream : file, optional
        Progress lines of the solver (stderr).
    """

    state_key = "state"
    # an interrupted network run still writes the outputs of its best state; a finished one, like a tube, removes
    # progress.json (a later --resume says it is finished)
    writes_outputs_when_interrupted = True
    keeps_progress_when_done = False

    def __init__(self, spec: NetworkSpec, source: str = "", stream=None):
        self.spec, self.name, self.source, self.stream = spec, spec.name, source or spec.name, stream
        self.stages = list(spec.stages)
        self._initial = None

    @classmethod
    def load(cls, source, overrides=None, max_iterations: int | None = None, stream=None) -> NetworkRun:
        """Read a network design (``load_network_design``) with its stages capped at ``max_iterations``."""
        spec = load_network_design(source, overrides=overrides)
        run = cls(spec.with_max_iterations(max_iterations), source if isinstance(source, str | Path) else "", stream)
        run.overrides, run.max_iterations = list(overrides or ()), max_iterations  # for the --resume hint
        return run

    def initial_curves(self) -> NetworkState:
        """The initial M-tubes (``render_initial.png`` and the initial mismatch), whatever state the design saved."""
        if self._initial is None:
            self._initial = initial_state(self.spec)
        return self._initial

    def initial(self) -> NetworkState:
        return NetworkState.from_dict(self.spec.state) if self.spec.state is not None else self.initial_curves()

    def state_from_dict(self, data: dict) -> NetworkState:
        return NetworkState.from_dict(data)

    def lock_text(self, state) -> str | None:
        return None if self.spec.doc is None else network_lock_text(self.spec, state)

    def check_export(self, lock: Path) -> None:
        if self.spec.state is None:

            raise DesignError(str(lock), [("network.state", "missing: not a run's lock file (nothing to export)")])

    def optimize(self, stage, state, checkpoint: Path, *, resume: bool, quiet: bool):
        return optimize_network(self.spec, stage, state, progress=not quiet, stream=self.stream,
                                checkpoint_path=checkpoint, resume=resume)

    def record(self, n: int, stage, result) -> dict:
        rec = {"name": stage.name, "variables": list(stage.variables), **result.summary()}
        rec["history"] = result.history
        rec["max_mismatch_mm"] = _joint_summary(self.spec, result.params)["max_mismatch_mm"]
        return rec

    def stage_line(self, n: int, stage) -> str:
        spec = self.spec
        first = (f"{spec.name}: {spec.num_tubes} tubes, {spec.num_connectors} connectors, K={spec.K}, M={spec.M}\n"
                 if n == 0 else "")
        return first + stage_line(n, len(self.stages), stage)

    def done_line(self, n: int, stage, result) -> str:
        mismatch = _joint_summary(self.spec, result.params)["max_mismatch_mm"]
        return (f"[{stage.name}] {result.status}: {result.iterations} iterations, {result.time_s:.1f} s, "
                f"max joint mismatch {mismatch:.3g} mm")

    def write_outputs(self, state, records, out_dir: Path, *, log, status, message, started, optimization_s,
                      render_size, fabrication, exporting) -> dict:
        return write_network_outputs(self.spec, state, self.initial_curves(), records, Path(out_dir), status=status,
                                     fabrication=fabrication, render_size=render_size, log=log,
                                     optimization_time_s=optimization_s, t_start=started)


def run_network(spec, out_dir, *, quiet: bool = False, max_iterations: int | None = None,
                fabrication: bool = True, render_size=(900, 700), stream=None, resume: bool = False) -> dict:
    """Optimize a network's stages and write its outputs into ``out_dir``.

    Parameters
    ----------
    spec : NetworkSpec, dict, str or Path
        A spec, or anything :func:`ctubes.network.load_network_design` reads (a lock file too: then
        the stages start from its ``[network.state]``).
    out_dir : str or Path
        Created if missing.
    quiet : bool
        No progress lines.
    max_iterations : int, optional
        Caps every stage's iterations (quick runs).
    fabrication : bool
        False skips the fabrication files whatever the design says.
    render_size : (width, height)
    resume : bool
        Continue a run in ``out_dir`` that was interrupted (or failed): the stages recorded in its
        ``progress.json`` are skipped and the interrupted one continues from its checkpoint.

    Returns
    -------
    dict
        The content of ``result.json``: ``status`` (``ok``, ``failed`` or ``interrupted``),
        ``stages`` (per-stage summary: iterations, times, terms, history), ``joints`` (mismatch at every
        joint in model units and mm), ``max_mismatch_mm``, ``max_quad_nonplanarity``, ``files``,
        ``self_intersections`` (intersecting quad pairs within and between tubes), ``state``
        (the final variables).
    """
    return _run(spec, out_dir, quiet=quiet, max_iterations=max_iterations, fabrication=fabrication,
                render_size=render_size, stream=stream, resume=resume).result


def _run(spec, out_dir, *, quiet, max_iterations, fabrication, render_size, stream, resume,
         overrides=None) -> RunOutcome:
    kind = (NetworkRun(spec.with_max_iterations(max_iterations), stream=stream) if isinstance(spec, NetworkSpec)
            else NetworkRun.load(spec, overrides=overrides, max_iterations=max_iterations, stream=stream))
    return run_kind(kind, out_dir, resume=resume, quiet=quiet, stream=stream, render_size=render_size,
                    fabrication=fabrication)


def _network_pictures(spec, state, state0, tubes, meshes, records, out: Path, render_size, files, notes) -> None:
    """``render.png``, ``render_initial.png`` and ``history.png``."""

    render_tube(tubes, out / "render.png", size=render_size, extra_meshes=meshes)
    files["render"] = "render.png"
    render_tube(network_tubes(spec, state0), out / "render_initial.png", size=render_size,
                extra_meshes=connector_meshes(spec, state0))
    files["render_initial"] = "render_initial.png"
    if records and any(r.get("history") for r in records):
        try:
            write_history_plot(records, out / "history.png")
            files["history"] = "history.png"
        except OSError:  # a full disk or a read-only folder: exit 74, not a note
            raise
        except Exception as exc:  # noqa: BLE001  (the plot is optional; keep every other output)
            notes.append(f"history.png skipped: {type(exc).__name__}: {exc}")


#: Narrowest strip (in the network's units) that is cut: the default of a single tube's
#: ``fabrication.min_strip_width``, read from the schema (a network design has no such key).
NETWORK_MIN_STRIP_WIDTH = next(key.default for path, key in walk() if path == "fabrication.min_strip_width")


def _network_fabrication(spec, tubes, out: Path, files, notes, connectors=()) -> dict | None:
    """The fabrication files of every tube on shared sheets; their summary (None when the design has none)."""

    opts = FabricationOptions.from_dict({"scale": spec.unit_mm, **spec.fabrication})
    width = min(narrowest_strip(t) for t in tubes) * opts.scale
    if width < NETWORK_MIN_STRIP_WIDTH:  # the single-tube rule of fabrication.min_strip_width, at its default
        text = (f"fabrication refused: the narrowest strip would be {width:.3g} {opts.units} wide, under "
                f"{NETWORK_MIN_STRIP_WIDTH:g} {opts.units}; give the network a larger network.unit_mm")
        notes.append(text)
        return {"failed": "too_small", "message": text}
    try:
        fres = fabricate(tubes, opts, out, connectors=connectors)
    except OSError:  # a full disk or a read-only folder: exit 74, not a note
        raise
    except Exception as exc:  # noqa: BLE001  (the tubes and the state are written already; say what failed)
        text = f"fabrication failed: {type(exc).__name__}: {exc}"
        notes.append(text)
        return {"failed": "fabrication_failed", "message": text}
    files.update({f"fabrication_{k}": Path(v).name for k, v in fres.files.items()})
    notes += [f"fabrication: {w}" for w in getattr(fres, "warnings", [])]
    # the same summary as a single tube's result.json: material use, labels skipped, warnings, parts per sheet
    summary = fres.to_dict()
    summary["files"] = {k: Path(v).name for k, v in fres.files.items()}
    return summary


def write_network_outputs(spec: NetworkSpec, state: NetworkState, state0: NetworkState, records: list, out: Path,
                          *, status: str = "ok", fabrication: bool = True, render_size=(900, 700), log=None,
                          optimization_time_s: float = 0.0, t_start: float | None = None) -> dict:
    """Every output of a network in ``state`` (meshes, renders, plot, fabrication, lock, ``result.json``).

    ``state0`` is the initial state (``render_initial.png`` and the initial mismatch). Returns the
    content of ``result.json`` (also written); ``total_time_s`` counts from ``t_start`` (default: now).
    """
    t0 = time.perf_counter() if t_start is None else t_start
    log = log or (lambda text: None)
    files, notes = {}, []
    tubes = network_tubes(spec, state)
    write_network_obj(out / "tube.obj", tubes)
    files["tube"] = "tube.obj"
    meshes = connector_meshes(spec, state)
    write_connectors_obj(out / "connectors.obj", meshes)
    files["connectors"] = "connectors.obj"
    _network_pictures(spec, state, state0, tubes, meshes, records, out, render_size, files, notes)
    fab_summary = _network_fabrication(spec, tubes, out, files, notes, meshes) if (
        fabrication and spec.fabrication is not None) else None
    if spec.doc is not None:  # a spec built in Python (fig21_spec()) has no document to lock
        atomic_write_text(out / "design.lock.toml", network_lock_text(spec, state))
        files["lock"] = "design.lock.toml"
    joints = _joint_summary(spec, state)
    if fab_summary is not None and fab_summary.get("failed"):  # requested files not written: the run has failed
        status = worst_status(status, fab_summary["failed"])
        log(f"error: {fab_summary['message']}")
    result = _network_result(spec, state, state0, tubes, records, status, fab_summary, joints)
    result.update({"optimization_time_s": optimization_time_s, "total_time_s": time.perf_counter() - t0,
                   "fabrication": fab_summary, "files": files, "notes": notes, "state": state.to_dict()})

    files["result"] = "result.json"
    files["report"] = "report.html"
    write_report(_jsonable(result), out / "report.html", view=view_iframe(tubes, meshes, title=spec.name))
    atomic_write_text(out / "result.json", json.dumps(_jsonable(result), indent=1))
    log(f"outputs written: max joint mismatch {joints['max_mismatch_mm']:.3g} mm")
    return _jsonable(result)


def _network_result(spec, state, state0, tubes, records, status, fab_summary, joints) -> dict:
    """The metrics of ``result.json`` (files, notes and times are added by the caller)."""
    hits = tube_intersections(tubes)
    return {
        "design": spec.name, "figure": spec.figure, "status": status, "kind": "network",
        "tubes": spec.num_tubes, "connectors": spec.num_connectors, "K": spec.K, "M": spec.M,
        "N": spec.connector.N, "unit_mm": spec.unit_mm, "strips": sum(t.num_strips for t in tubes),
        "objective": records[-1]["objective"] if records else None,
        "segments": None if fab_summary is None else fab_summary.get("segments"),
        "sheets": None if fab_summary is None else fab_summary.get("sheets"),
        "stages": records,  # with their per-iteration history, as ctubes run writes it
        "initial_max_mismatch_mm": _joint_summary(spec, state0)["max_mismatch_mm"],
        **joints,
        "max_quad_nonplanarity": max(t.metrics()["max_quad_nonplanarity"] for t in tubes),
        "min_gluing_edge_length": min(t.metrics()["min_gluing_edge_length"] for t in tubes),
        "self_intersections": None if hits is None else len(hits),
        "intersecting_quads": None if hits is None else [list(map(list, h)) for h in hits[:20]],
        "connector_displacement_mm": float(np.max(np.linalg.norm(state.positions - spec.positions, axis=1))
                                           * spec.unit_mm),
    }


def export_network(lock, out=None, *, overrides=None, quiet: bool = False, stream=None) -> RunOutcome:
    """Re-export a network run from its ``design.lock.toml`` without optimizing (``ctubes export``).

    Returns a :class:`ctubes.runs.outcome.RunOutcome`; ``--set network.fabrication.*=...`` style overrides change
    the fabrication files.
    """
    lock = Path(lock)
    return export_kind(NetworkRun.load(lock, overrides=overrides), lock, out, quiet=quiet, stream=stream)


def run_network_design(source, out=None, *, overrides=None, quiet: bool = False, max_iterations: int | None = None,
                       fabrication: bool = True, render_size=(900, 700), stream=None, resume: bool = False):
    """Load (with ``--set`` style overrides), run, return a :class:`ctubes.runs.outcome.RunOutcome`.

    ``out`` defaults to ``ctubes-out/<design name>``. Bad input raises
    :class:`ctubes.design.DesignError` before any work; the outcome's exit code is 0 (ok),
    3 (an optimization stage failed) or 130 (interrupted).
    """
    return _run(source, out, quiet=quiet, max_iterations=max_iterations, fabrication=fabrication,
                render_size=render_size, stream=stream, resume=resume, overrides=overrides)
