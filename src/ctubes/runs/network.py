"""Run a network design: the paper's two stages, then every output, written atomically into a folder.

Run folder::

    tube.obj          all tubes, one group per strip per tube (tube03_strip_1) and tube03_directrix
    connectors.obj    one group per connector (connector05)
    render.png        tubes (one colour per strip) with the connectors in grey; render_initial.png
    history.png       objective terms over the iterations of both stages
    result.json       per-stage iterations, times and terms; the mismatch at every joint in mm
    strips.svg ...    fabrication files (ctubes.fabrication, every tube on shared sheets)
    design.lock.toml  the design with the variables reached, [network.state] (ctubes export re-exports it)
    progress.json     the stages done and the state after them (ctubes run --resume continues from it)
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from ctubes.design.network import load_network_design
from ctubes.io.atomic import atomic_write_text
from ctubes.io.mesh import tube_mesh
from ctubes.network.connectors import connector_mesh, rotation_matrix
from ctubes.network.problem import NetworkState, initial_state, joint_mismatch, network_tubes
from ctubes.network.solver import optimize_network
from ctubes.network.spec import NetworkSpec
from ctubes.runs.outcome import _jsonable


def _fmt(p) -> str:
    return " ".join(f"{c:.12g}" for c in p)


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
    import copy

    from ctubes.design.lock import toml_dumps

    if spec.doc is None:
        raise ValueError(f"network {spec.name!r} was not read from a design document: no lock file can rebuild it")
    doc = copy.deepcopy(spec.doc)
    doc.setdefault("design", {}).setdefault("name", spec.name)
    doc["network"]["state"] = state.to_dict()
    header = (f"# ctubes lock file: the design {spec.name!r} as run, with the variables it reached in\n"
              "# [network.state]. `ctubes export` re-exports it; `ctubes run` on it continues from that state.\n")
    return header + toml_dumps(doc)


def _save_progress(spec, out: Path, state, records) -> None:
    """After each stage: ``progress.json`` (for ``--resume``) and the lock file with the state so far."""
    progress = {"design": spec.name, "stages_total": len(spec.stages), "stages": records, "state": state.to_dict()}
    atomic_write_text(out / "progress.json", json.dumps(_jsonable(progress)))
    if spec.doc is not None:
        atomic_write_text(out / "design.lock.toml", network_lock_text(spec, state))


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
        ``progress.json`` are skipped and the next one starts from the state saved there (the best
        state of an interrupted stage; the L-BFGS memory is not kept).

    Returns
    -------
    dict
        The content of ``result.json``: ``status`` (``ok``, ``failed`` or ``interrupted``),
        ``stages`` (per-stage summary: iterations, times, terms, history), ``joints`` (mismatch at every
        joint in model units and mm), ``max_mismatch_mm``, ``max_quad_nonplanarity``, ``files``,
        ``self_intersections`` (intersecting quad pairs within and between tubes), ``state``
        (the final variables).
    """
    t_start = time.perf_counter()
    if not isinstance(spec, NetworkSpec):
        spec = load_network_design(spec)
    spec = spec.with_max_iterations(max_iterations)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stream = stream or sys.stderr

    def log(text):
        if not quiet:
            stream.write(text + "\n")
            stream.flush()

    state0 = initial_state(spec)
    state = NetworkState.from_dict(spec.state) if spec.state is not None else state0
    records, status, done = [], "ok", 0
    progress = out / "progress.json"
    if resume and progress.is_file():
        saved = json.loads(progress.read_text())
        if saved.get("design") == spec.name and saved.get("stages_total") == len(spec.stages):
            records, done = list(saved["stages"]), len(saved["stages"])
            state = NetworkState.from_dict(saved["state"])
            log(f"resuming {spec.name}: {done} of {len(spec.stages)} stage(s) already done")
        else:
            log(f"{progress} belongs to another design or stage list: running from the start")
    log(f"{spec.name}: {spec.num_tubes} tubes, {spec.num_connectors} connectors, K={spec.K}, M={spec.M}")
    for stage in spec.stages[done:]:
        res = optimize_network(spec, stage, state, progress=not quiet, stream=stream)
        rec = {"name": stage.name, "variables": list(stage.variables), **res.summary()}
        rec["history"] = res.history
        rec["max_mismatch_mm"] = _joint_summary(spec, res.state)["max_mismatch_mm"]
        log(f"[{stage.name}] {res.status}: {res.iterations} iterations, {res.time_s:.1f} s, "
            f"max joint mismatch {rec['max_mismatch_mm']:.3g} mm")
        state = res.state  # the best state reached, also when interrupted or failed
        if res.status in ("interrupted", "failed"):
            _save_progress(spec, out, state, records)  # the stage is redone on --resume, from its best state
            records.append(rec)
            status = res.status
            break
        records.append(rec)
        _save_progress(spec, out, state, records)
    t_opt = time.perf_counter()
    result = write_network_outputs(spec, state, state0, records, out, status=status, fabrication=fabrication,
                                   render_size=render_size, log=log, optimization_time_s=t_opt - t_start,
                                   t_start=t_start)
    if status != "ok":
        log(f"state saved in {out / 'design.lock.toml'}; continue with `ctubes run <design> --out {out} --resume`")
    return result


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
    from ctubes.viz.render import render_tube

    render_tube(tubes, out / "render.png", size=render_size, extra_meshes=meshes)
    files["render"] = "render.png"
    render_tube(network_tubes(spec, state0), out / "render_initial.png", size=render_size,
                extra_meshes=connector_meshes(spec, state0))
    files["render_initial"] = "render_initial.png"
    if records and any(r.get("history") for r in records):
        try:
            from ctubes.runs.report import write_history_plot

            write_history_plot(records, out / "history.png")
            files["history"] = "history.png"
        except Exception as exc:  # the plot is optional; keep every other output
            notes.append(f"history.png skipped: {type(exc).__name__}: {exc}")
    fab_summary = None
    if fabrication and spec.fabrication is not None:
        from ctubes.fabrication import FabricationOptions, fabricate

        opts = FabricationOptions.from_dict({"scale": spec.unit_mm, **spec.fabrication})
        try:
            fres = fabricate(tubes, opts, out)
            fab_summary = {"strips": fres.strips, "sheets": fres.sheets, "segments": fres.segments,
                           "files": {k: Path(v).name for k, v in fres.files.items()}}
            files.update({f"fabrication_{k}": Path(v).name for k, v in fres.files.items()})
            notes += [f"fabrication: {w}" for w in getattr(fres, "warnings", [])]
        except ValueError as exc:
            notes.append(f"fabrication failed: {exc}")
    if spec.doc is not None:  # a spec built in Python (fig21_spec()) has no document to lock
        atomic_write_text(out / "design.lock.toml", network_lock_text(spec, state))
        files["lock"] = "design.lock.toml"
    initial = _joint_summary(spec, state0)
    joints = _joint_summary(spec, state)
    try:
        from ctubes.core.intersections import tube_intersections

        hits = tube_intersections(tubes)
    except ImportError:
        hits = None
    result = {
        "design": spec.name, "figure": spec.figure, "status": status, "kind": "network",
        "tubes": spec.num_tubes, "connectors": spec.num_connectors, "K": spec.K, "M": spec.M,
        "N": spec.connector.N, "unit_mm": spec.unit_mm, "strips": sum(t.num_strips for t in tubes),
        "objective": records[-1]["objective"] if records else None,
        "segments": None if fab_summary is None else fab_summary["segments"],
        "sheets": None if fab_summary is None else fab_summary["sheets"],
        "stages": records,  # with their per-iteration history, as ctubes run writes it
        "initial_max_mismatch_mm": initial["max_mismatch_mm"],
        **joints,
        "max_quad_nonplanarity": max(t.metrics()["max_quad_nonplanarity"] for t in tubes),
        "min_gluing_edge_length": min(t.metrics()["min_gluing_edge_length"] for t in tubes),
        "self_intersections": None if hits is None else len(hits),
        "intersecting_quads": None if hits is None else [list(map(list, h)) for h in hits[:20]],
        "connector_displacement_mm": float(np.max(np.linalg.norm(state.positions - spec.positions, axis=1))
                                           * spec.unit_mm),
        "optimization_time_s": optimization_time_s, "total_time_s": time.perf_counter() - t0,
        "fabrication": fab_summary, "files": files, "notes": notes,
        "state": state.to_dict(),
    }
    from ctubes.runs.report import view_iframe, write_report

    files["result"] = "result.json"
    files["report"] = "report.html"
    write_report(_jsonable(result), out / "report.html", view=view_iframe(tubes, meshes, title=spec.name))
    atomic_write_text(out / "result.json", json.dumps(_jsonable(result), indent=1))
    log(f"wrote {out}: max joint mismatch {joints['max_mismatch_mm']:.3g} mm")
    return _jsonable(result)


def export_network(lock, out=None, *, overrides=None, quiet: bool = False, stream=None):
    """Re-export a network run from its ``design.lock.toml`` without optimizing (``ctubes export``).

    Returns a :class:`ctubes.runs.pipeline.RunOutcome`; ``--set network.fabrication.*=...`` style overrides change
    the fabrication files.
    """
    from ctubes.design.schema import DesignError
    from ctubes.runs.outcome import EXIT_OK, RunOutcome

    lock = Path(lock)
    spec = load_network_design(lock, overrides=overrides)
    if spec.state is None:
        raise DesignError(str(lock), [("network.state", "missing: not a run's lock file (nothing to export)")])
    out_dir = Path(out) if out is not None else lock.parent
    out_dir.mkdir(parents=True, exist_ok=True)
    old = {}
    if (lock.parent / "result.json").is_file():
        old = json.loads((lock.parent / "result.json").read_text())
    records = old.get("stages", []) if old.get("design") == spec.name else []
    stream = stream or sys.stderr

    def log(text):
        if not quiet:
            stream.write(text + "\n")
            stream.flush()

    result = write_network_outputs(spec, NetworkState.from_dict(spec.state), initial_state(spec), records, out_dir,
                                   log=log)
    return RunOutcome("ok", EXIT_OK, out_dir, result, "re-exported")


def run_network_design(source, out=None, *, overrides=None, quiet: bool = False, max_iterations: int | None = None,
                       fabrication: bool = True, render_size=(900, 700), stream=None, resume: bool = False):
    """CLI entry point: load (with ``--set`` style overrides), run, return a :class:`ctubes.runs.outcome.RunOutcome`.

    ``out`` defaults to ``ctubes-out/<design name>``. Bad input raises
    :class:`ctubes.design.DesignError` before any work; the outcome's exit code is 0 (ok),
    3 (an optimization stage failed) or 130 (interrupted).
    """
    from ctubes.runs.outcome import EXIT_INTERRUPTED, EXIT_OK, EXIT_OPTIMIZATION, RunOutcome

    spec = load_network_design(source, overrides=overrides)
    out_dir = Path(out) if out is not None else Path("ctubes-out") / spec.name
    result = run_network(spec, out_dir, quiet=quiet, max_iterations=max_iterations, fabrication=fabrication,
                         render_size=render_size, stream=stream, resume=resume)
    status = result["status"]
    code = {"ok": EXIT_OK, "interrupted": EXIT_INTERRUPTED}.get(status, EXIT_OPTIMIZATION)
    failed = [s for s in result["stages"] if s["status"] in ("failed", "interrupted")]
    message = "" if not failed else f"stage {failed[0]['name']!r}: {failed[0]['message']}"
    return RunOutcome(status, code, out_dir, result, message)
