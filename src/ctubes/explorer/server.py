"""The viser page: 3D tube, draggable control points, controls, live metrics, optimize, flat view, files.

:func:`start` returns a running :class:`ExplorerServer` (``.url``, ``.state``,
``.stop()``); :func:`serve` prints the URL and blocks until Ctrl-C. The page is
served on 127.0.0.1 at a free port unless told otherwise.

The per-update path is: a control's callback -> :meth:`ExplorerState.apply` (or
``preview`` while dragging) -> one jitted construction -> the strip meshes'
vertex buffers replaced in place (same topology) in one atomic batch -> metrics.
Drag events are coalesced: while one update runs, only the newest pending
position is kept, so the view never lags behind the mouse by more than one update.
"""

from __future__ import annotations

import contextlib
import threading
import time
import webbrowser
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ctubes.core.metrics import closure_report, strip_edges
from ctubes.errors import CTubeError
from ctubes.explorer.design import (
    APEX_MODES,
    NORMAL_MODES,
    SYMMETRIES,
    ExplorerDesign,
    TubeNetworkDesignError,
    example_design,
    profile_radius,
    with_K,
    with_M,
    with_sides,
)
from ctubes.explorer.files import (
    FeatureUnavailableError,
    design_text,
    export_fabrication,
    from_tube_params,
    save_design,
    sheets_png,
    tube_params,
    zip_files,
)
from ctubes.explorer.flat import flat_view_png
from ctubes.explorer.live_metrics import live_metrics, metrics_markdown
from ctubes.explorer.state import Change, ExplorerState
from ctubes.explorer.symmetry import images, symmetric_move
from ctubes.viz.palette import strip_color
from ctubes.viz.snapshot import snapshot_html

#: Stages offered when the design file has none: (variables, {term: weight}).
PRESET_STAGES = {
    "closure": (["control_points"], {"target_fit": 1.0, "closure": 1.0}),
    "closure_exact": (["control_points"], {"target_fit": 1.0, "closure_exact": 1.0}),
    "c-tube": (["control_points", "plane_normals", "apex"],
               {"target_fit": 1.0, "closure": 1.0, "normal_smoothness": 0.1, "apex_smoothness": 0.1,
                "unit_normals": 1.0}),
}
#: Terms a line-network generatrix can be optimized with: each is a sum over gluing curves (vertices) or over
#: the directrix, so the graph's strips do not enter. The others measure the polygon's strips or cyclic order.
NETWORK_TERMS = ("target_fit", "pointwise_fit", "closure_exact", "gluing_edges", "normal_smoothness",
                 "apex_smoothness", "unit_normals", "diameter")
#: Stages offered for a line network when the design file has none.
NETWORK_PRESET_STAGES = {
    "network-fit": (["control_points", "plane_normals", "apex"],
                    {"target_fit": 1.0, "gluing_edges": 1.0, "normal_smoothness": 0.1, "apex_smoothness": 0.1,
                     "unit_normals": 1.0}),
    "closure_exact": PRESET_STAGES["closure_exact"],
}
#: Term names shown with a weight input, in the page's order.
WEIGHT_TERMS = ("target_fit", "pointwise_fit", "closure", "closure_exact", "gluing_edges", "normal_smoothness",
                "apex_smoothness", "unit_normals", "diameter", "surface", "orientation", "tangency",
                "quad_distance", "self_repulsion", "end_match")


NO_ERROR_HTML = '<div id="ctubes-error"></div>'
#: Why Optimize is off for the single-tube kinds the explorer's optimizer does not model.
OPTIMIZE_UNAVAILABLE = {
    "cone_net": "Optimize is off for double cone-nets: the optimizer changes the usual tube's variables, not the "
                "cone-net's construction (apices and lengths). `ctubes run` optimizes the usual tube and builds "
                "the cone-net on its directrix.",
}
#: The page's lighting presets (see ``ExplorerServer._set_lighting``).
LIGHTING = ("fast", "studio")
#: Most segments drawn for the directrix: a smooth curve needs no more on screen, and every drawn segment
#: costs the page (at M = 2000 the full polyline took ~40 ms a frame in software WebGL).
DIRECTRIX_DRAW_SEGMENTS = 256

#: The flat view is redrawn once a control has rested this long, s (at M = 2000 it costs ~110 ms of CPU, which a
#: dragged slider would otherwise spend on every value while the browser needs the cores to draw).
FLAT_VIEW_QUIET_S = 0.25

#: Shortest interval between live-metric refreshes, seconds: each one re-renders the page's panel. The newest
#: tube's metrics always follow (at the end of the interval).
METRICS_INTERVAL = 0.25


@dataclass
class UpdateTiming:
    """Server-side cost of one update, seconds: construction and scene update (mesh buffers sent).

    ``sent_at`` is the wall-clock time (``time.time()``) the mesh messages were flushed to the page.
    """

    revision: int
    build_s: float
    scene_s: float
    preview: bool
    sent_at: float = 0.0


class LatestWorker:
    """A thread that runs the most recently submitted job; older pending jobs are dropped.

    ``submit(job, delay)`` holds the job until ``delay`` seconds have passed with no newer submission,
    so work that only matters once a control rests (the flat view) is not redone for every value of a
    dragged slider. ``min_interval`` spaces the starts of consecutive jobs (the newest one runs at the
    end of the interval): live metrics refresh a few times a second while something moves, and at once
    after a rest.
    """

    def __init__(self, name: str, min_interval: float = 0.0):
        self._cv = threading.Condition()
        self._job = None
        self._due = 0.0
        self._min_interval = float(min_interval)
        self._last_start = -np.inf
        self._busy = False
        self._stopped = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, job, delay: float = 0.0) -> None:
        with self._cv:
            self._job = job
            self._due = max(time.monotonic() + delay, self._last_start + self._min_interval)
            self._cv.notify_all()

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._stopped and (self._job is None or time.monotonic() < self._due):
                    self._cv.wait(None if self._job is None else max(self._due - time.monotonic(), 0.0))
                if self._stopped:
                    return
                job, self._job, self._busy = self._job, None, True
                self._last_start = time.monotonic()
            try:
                job()
            except Exception as exc:  # noqa: BLE001  (a failing preview must not kill the worker)
                print(f"ctubes explorer: background job failed: {type(exc).__name__}: {exc}", flush=True)
            finally:
                with self._cv:
                    self._busy = False
                    self._cv.notify_all()

    def wait_idle(self, timeout: float = 30.0) -> bool:
        with self._cv:
            return self._cv.wait_for(lambda: self._job is None and not self._busy, timeout)

    def stop(self) -> None:
        with self._cv:
            self._stopped = True
            self._cv.notify_all()
        self._thread.join(timeout=10)


def _strip_buffers(vertices: np.ndarray, closed_generatrix: bool, edges=None) -> list[np.ndarray]:
    """Per-strip vertex buffers ``(2M, 3)`` float32: rung ``j`` is rows ``2j`` (curve u) and ``2j + 1`` (curve v).

    Strip ``s`` lies between gluing curves ``(u, v) = edges[s]`` (a line network's graph edges), or
    ``(s, s + 1)`` around the generatrix when ``edges`` is None.
    """
    V = np.asarray(vertices, dtype=np.float32)
    N = V.shape[1]
    if edges is None:
        edges = strip_edges(N, closed_generatrix)
    return [np.stack([V[:, u], V[:, v]], axis=1).reshape(-1, 3) for u, v in np.asarray(edges).reshape(-1, 2)]


def _drawn_polyline(points: np.ndarray, max_segments: int) -> np.ndarray:
    """Every k-th point of a polyline (first and last kept) so that at most ``max_segments`` segments are drawn."""
    P = np.asarray(points, dtype=np.float32)
    step = max(1, -(-(len(P) - 1) // max_segments))
    index = np.arange(0, len(P), step)
    if index[-1] != len(P) - 1:
        index = np.append(index, len(P) - 1)
    return P[index]


def _strip_faces(M: int, flip: bool = False) -> np.ndarray:
    j = np.arange(M - 1, dtype=np.uint32)[:, None]
    a, b, c, d = 2 * j, 2 * j + 1, 2 * j + 3, 2 * j + 2
    if flip:
        b, d = d, b
    return np.concatenate([np.hstack([a, b, c]), np.hstack([a, c, d])], axis=0)


def _faces_point_inward(vertices: np.ndarray, directrix: np.ndarray) -> bool:
    """Whether :func:`_strip_faces`' triangles face the directrix (their normals point into the tube)."""
    V = np.asarray(vertices, dtype=float)
    A, B, C = V[:-1], V[:-1, np.r_[1:V.shape[1], 0]], V[1:, np.r_[1:V.shape[1], 0]]  # a, b, c of each quad
    normal = np.cross(B - A, C - A)
    outward = (A + B + C) / 3 - np.asarray(directrix, dtype=float)[:-1, None]
    return float(np.sum(normal * outward)) < 0.0


def _strip_side(tube) -> str:
    """``"front"`` when the tube is closed all round (no view of its inside); else ``"double"``.

    Culling the inside halves the triangles the page rasterizes, which is most of a frame's cost at
    M = 2000 when the browser has no GPU.
    """
    return "front" if tube.closed_generatrix and tube.closed_directrix else "double"


class ExplorerServer:
    """A running explorer.

    Parameters
    ----------
    design : ExplorerDesign
    host : str
    port : int
        0 picks a free port.
    base : ctubes.design.Design, optional
        The design file the page started from (its stages, fabrication and units are reused).
    out_dir : str or Path
        Where Save and Export write (``<name>.toml`` and ``<name>-fabrication/``).

    Attributes
    ----------
    url : str
    state : ExplorerState
    timings : deque of UpdateTiming
    """

    def __init__(self, design: ExplorerDesign, host: str = "127.0.0.1", port: int = 0, base=None,
                 out_dir=".", verbose: bool = False, warm_up: bool = False):
        import viser

        self.state = ExplorerState(design)
        self.base = base
        self.out_dir = Path(out_dir)
        self.timings: deque[UpdateTiming] = deque(maxlen=1000)
        self.last_saved: Path | None = None
        self.last_export: dict | None = None
        self.optimize_status = "idle"
        self.objective_history: list[float] = []
        self._syncing = False
        self._topology = None
        self._strip_handles = []
        self._directrix_handle = None
        self._points_handle = None
        self._gizmos = []
        self._hemisphere = None
        self._dragging: int | None = None
        self._partners = None
        self._pending = None
        self._pending_lock = threading.Lock()
        self._drag_worker = threading.Lock()
        # Every edit from the page (controls, drags, undo/redo) runs on this one thread, in order.
        self._edits = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ctubes-explorer-edits")
        self.metrics_timings: deque[float] = deque(maxlen=1000)
        self.metrics_revision = -1
        self._metrics_worker = LatestWorker("ctubes-explorer-metrics", min_interval=METRICS_INTERVAL)
        self._flat_worker = LatestWorker("ctubes-explorer-flat")
        self._opt_thread: threading.Thread | None = None
        self._stop_opt = threading.Event()
        self.verbose = verbose
        with self._quiet():  # viser prints a banner; serve() prints the one line the user needs
            self.server = viser.ViserServer(host=host, port=port, label="ctubes explorer", verbose=verbose)
        self.host = host
        self.port = int(self.server.get_port())
        self.url = f"http://{host}:{self.port}"
        self.server.scene.set_up_direction("+z")
        # Shadows cost a second render pass per frame and add nothing to judging a tube's shape.
        self.server.scene.configure_default_lights(True, cast_shadow=False)
        self._set_lighting("fast")
        self._build_gui()
        with self.state._lock:
            self._render(Change(self.state.design, self.state.tube, None, 0, False, self.state.build_s))
            self.state.subscribe(self._on_change)
        self._set_camera_default()
        self._warm_thread = None
        if warm_up:
            self._warm_thread = threading.Thread(target=_warm_up, args=(design.M, design.N),
                                                 name="ctubes-explorer-warm-up", daemon=True)
            self._warm_thread.start()

    # -- lifecycle ---------------------------------------------------------------------------------
    def stop(self) -> None:
        """Stop a running optimization and the server."""
        self._stop_opt.set()
        if self._opt_thread is not None:
            self._opt_thread.join(timeout=10)
        if self._warm_thread is not None:
            self._warm_thread.join(timeout=120)  # XLA aborts the process if it exits mid-compilation
        self._edits.shutdown(wait=True, cancel_futures=True)
        self._metrics_worker.stop()
        self._flat_worker.stop()
        with self._quiet():
            self.server.stop()

    def _quiet(self):
        import io

        return contextlib.nullcontext() if self.verbose else contextlib.redirect_stdout(io.StringIO())

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    def _set_camera_default(self) -> None:
        X = self.state.tube.directrix
        c = 0.5 * (X.min(axis=0) + X.max(axis=0))
        r = float(np.linalg.norm(np.ptp(X, axis=0)))
        self.server.initial_camera.look_at = tuple(c)
        self.server.initial_camera.position = tuple(c + r * np.array([0.6, -0.6, 0.45]))

    # -- GUI ---------------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        d = self.state.design
        size = float(np.linalg.norm(np.ptp(d.control_points, axis=0))) or 1.0
        self._size = size
        gui.configure_theme(control_width="large")
        self.error_html = gui.add_html(NO_ERROR_HTML)
        self.metrics_html = gui.add_html("")
        with gui.add_folder("History"):
            self.undo_button = gui.add_button("Undo", icon=None, disabled=True)
            self.redo_button = gui.add_button("Redo", disabled=True)
        self.undo_button.on_click(lambda _: self._edits.submit(_guarded, lambda _v: self.state.undo(), None))
        self.redo_button.on_click(lambda _: self._edits.submit(_guarded, lambda _v: self.state.redo(), None))
        tabs = gui.add_tab_group()
        with tabs.add_tab("Design"):
            with gui.add_folder("Generatrix"):
                self.feature_html = gui.add_html(_feature_note(d))
                self.sides = gui.add_slider("sides", 2, max(12, d.sides_shown), 1, int(d.sides_shown))
                self.radius = gui.add_number("radius", float(d.radius), step=size * 1e-3)
                self.theta = gui.add_slider("rotation (deg)", -180.0, 180.0, 1.0, float(d.theta))
            with gui.add_folder("Directrix"):
                self.K = gui.add_slider("K", 3 if d.closed else 2, max(60, d.K), 1, int(d.K))
                self.M = gui.add_number("M", int(d.M), step=1)
                self.show_handles = gui.add_checkbox("drag handles", True)
            with gui.add_folder("View", expand_by_default=False):
                self.lighting = gui.add_dropdown("lighting", tuple(LIGHTING), initial_value="fast")
            with gui.add_folder("Construction"):
                self.apex_mode = gui.add_dropdown("apex mode", APEX_MODES, initial_value=d.apex_mode)
                self.apex_value = gui.add_slider("apex value", 0.0, 2.0, 0.01, float(d.apex_value))
                self.normal_mode = gui.add_dropdown("plane normals", NORMAL_MODES, initial_value=d.normal_mode)
                self.symmetry = gui.add_dropdown("symmetry", SYMMETRIES, initial_value=d.symmetry)
                self.symmetry_order = gui.add_slider("symmetry order", 2, 12, 1, int(d.symmetry_order))
        with tabs.add_tab("Optimize"):
            stages = self._stage_names()
            self.stage = gui.add_dropdown("stage", stages, initial_value=d.stage if d.stage in stages else stages[0])
            self.max_iterations = gui.add_number("max iterations", 200, min=1, step=1)
            self.update_every = gui.add_number("view every (iterations)", 5, min=1, step=1)
            with gui.add_folder("Term weights"):
                self.weights = {name: gui.add_number(name, float(d.weights.get(name, 0.0)), min=0.0, step=0.1)
                                for name in WEIGHT_TERMS}
            self.optimize_button = gui.add_button("Optimize", color="green")
            self.stop_button = gui.add_button("Stop", color="red", disabled=True)
            self.optimize_html = gui.add_html('<div id="ctubes-optimize">idle</div>')
        with tabs.add_tab("Flat"):
            self.flat_auto = gui.add_checkbox("update after each change", True)
            self.flat_refresh = gui.add_button("Refresh flat view")
            self.flat_image = gui.add_image(np.full((8, 8, 3), 255, dtype=np.uint8), label="unrolled strips",
                                            format="png")
            self.sheets_button = gui.add_button("Lay out on sheets (fabrication)")
            self.sheets_html = gui.add_html('<div id="ctubes-sheets"></div>')
        with tabs.add_tab("Files"):
            self.save_path = gui.add_text("design file", str(self.out_dir / f"{d.name}.toml"))
            self.export_dir = gui.add_text("export folder", str(self.out_dir / f"{d.name}-fabrication"))
            self.save_button = gui.add_button("Save design")
            self.export_button = gui.add_button("Export fabrication files")
            self.download_design = gui.add_button("Download design file")
            self.download_export = gui.add_button("Download fabrication files (zip)")
            self.download_snapshot = gui.add_button("Download HTML snapshot")
            self.files_html = gui.add_html('<div id="ctubes-files"></div>')
        if not self.state.design.weights:
            self._apply_stage_weights(self.stage.value, record=False)
        self._disable_controls_that_do_not_apply(d)

        def on(handle, fn):
            # Async: runs on the event loop in arrival order and hands the edit to the one edit worker, so
            # quick slider moves are applied in order. Events without a client are the server's own syncs.
            @handle.on_update
            async def _(event):
                if event.client is None or self._syncing:
                    return
                self._edits.submit(_guarded, lambda v: self._merged(handle.label, fn, v), event.target.value)

        on(self.sides, lambda v: self.state.apply(lambda d: with_sides(d, int(v))))
        on(self.radius, lambda v: self.state.apply(radius=float(v)))
        on(self.theta, lambda v: self.state.apply(theta=float(v)))
        on(self.K, lambda v: self.state.apply(lambda d: with_K(d, int(v))))
        on(self.M, lambda v: self.state.apply(lambda d: with_M(d, v)))
        on(self.apex_mode, lambda v: self.state.apply(apex_mode=v))
        on(self.apex_value, lambda v: self.state.apply(apex_value=float(v)))
        on(self.normal_mode, lambda v: self.state.apply(normal_mode=v))
        on(self.symmetry, lambda v: self.state.apply(symmetry=v))
        on(self.symmetry_order, lambda v: self.state.apply(symmetry_order=int(v)))
        on(self.stage, lambda v: self._apply_stage_weights(v))
        on(self.show_handles, lambda v: self._set_handles_visible(bool(v)))
        on(self.lighting, lambda v: self._set_lighting(v))
        for name, handle in self.weights.items():
            on(handle, lambda v, name=name: self.state.apply(weights={**self.state.design.weights, name: float(v)}))
        self.optimize_button.on_click(lambda _: self.start_optimize())
        self.stop_button.on_click(lambda _: self._stop_opt.set())
        self.flat_refresh.on_click(lambda _: self._flat_worker.submit(self._update_flat))
        self.sheets_button.on_click(lambda _: self._flat_worker.submit(self.update_sheets))
        self.save_button.on_click(lambda _: self.save())
        self.export_button.on_click(lambda _: self.export())
        self.download_design.on_click(lambda e: self._download_design(e.client))
        self.download_export.on_click(lambda e: self._download_export(e.client))
        self.download_snapshot.on_click(lambda e: self._download_snapshot(e.client))

    def _disable_controls_that_do_not_apply(self, d: ExplorerDesign) -> None:
        """Line networks and double cone-nets: controls their construction ignores are disabled (see the note)."""
        if d.kind == "tube":
            return
        if d.kind == "cone_net":
            # N is one vertex per apex, the cross-section lies on the axes and the planes contain them.
            for handle in (self.sides, self.theta, self.normal_mode):
                handle.disabled = True
            self.optimize_button.disabled = True
            self._set_optimize_status("unavailable", OPTIMIZE_UNAVAILABLE[d.kind])
            return
        if d.network_preset is None:
            self.sides.disabled = True
        self._set_optimize_status("idle", "line network: only terms summed over gluing curves or the directrix "
                                          "are offered (" + ", ".join(NETWORK_TERMS) + ")")

    def _stage_names(self) -> list[str]:
        names = []
        if self.base is not None:
            names = [s.get("name") or f"stage-{n + 1}" for n, s in enumerate(self.base.stages)]
        return names + [n for n in self._presets() if n not in names]

    def _presets(self) -> dict:
        return NETWORK_PRESET_STAGES if self.state.design.kind == "line_network" else PRESET_STAGES

    def _stage_spec(self, name: str) -> tuple[list[str], dict[str, float], dict[str, dict], int | None]:
        """Variables, default weights, term args and max iterations of stage ``name``."""
        if self.base is not None:
            for n, s in enumerate(self.base.stages):
                if (s.get("name") or f"stage-{n + 1}") == name:
                    weights = {t["name"]: float(t["weight"]) for t in s["terms"]}
                    args = {t["name"]: dict(t.get("args") or {}) for t in s["terms"]}
                    return list(s["variables"]), weights, args, int(s.get("max_iterations", 200))
        variables, weights = self._presets()[name]
        return list(variables), dict(weights), {}, None

    def _apply_stage_weights(self, name: str, record: bool = True) -> None:
        _, weights, _, iterations = self._stage_spec(name)
        full = {t: float(weights.get(t, 0.0)) for t in WEIGHT_TERMS}
        if iterations:
            self.max_iterations.value = iterations
        if record:
            self.state.apply(weights=full, stage=name)
        else:
            self.state.design = self.state.design.replace(weights=full, stage=name)
            self._sync_gui(self.state.design)

    def _merged(self, key: str, fn, value) -> None:
        # viser sends a slider's every value while it is dragged and no "end": quick successive values of one
        # control make one undo step (ExplorerState.merging).
        with self.state.merging(key):
            fn(value)

    def _set_lighting(self, name: str) -> None:
        """``fast``: default lights plus a hemisphere light; ``studio``: viser's image-based (HDRI) lighting.

        The HDRI costs about 40 % of each frame when the browser renders WebGL in software (no GPU).
        """
        if name not in LIGHTING:
            raise ValueError(f"lighting: expected one of {sorted(LIGHTING)}, received {name!r}")
        scene = self.server.scene
        if name == "studio":
            scene.configure_environment_map("warehouse")
            if self._hemisphere is not None:
                self._hemisphere.remove()
                self._hemisphere = None
        else:
            scene.configure_environment_map(None)
            if self._hemisphere is None:
                self._hemisphere = scene.add_light_hemisphere(
                    "/lights/hemisphere", sky_color=(255, 255, 255), ground_color=(90, 90, 100), intensity=1.5)

    def _set_handles_visible(self, visible: bool) -> None:
        for g in self._gizmos:
            g.visible = visible

    def _sync_gui(self, d: ExplorerDesign) -> None:
        self._syncing = True
        try:
            self.sides.value = int(min(d.sides_shown, self.sides.max))
            self.radius.value = float(d.radius)
            self.theta.value = float(np.clip(d.theta, -180, 180))
            self.K.value = int(min(d.K, self.K.max))
            self.M.value = int(d.M)
            self.apex_mode.value = d.apex_mode
            self.apex_value.value = float(np.clip(d.apex_value, 0.0, 2.0))
            self.normal_mode.value = d.normal_mode
            self.symmetry.value = d.symmetry
            self.symmetry_order.value = int(d.symmetry_order)
            if d.stage in self.stage.options:
                self.stage.value = d.stage
            for name, handle in self.weights.items():
                handle.value = float(d.weights.get(name, 0.0))
            self.undo_button.disabled = not self.state.can_undo
            self.redo_button.disabled = not self.state.can_redo
        finally:
            self._syncing = False

    # -- scene -------------------------------------------------------------------------------------
    def _on_change(self, change: Change) -> None:
        self._render(change)

    def _render(self, change: Change) -> None:
        t0 = time.perf_counter()
        if change.error is not None:
            self.error_html.content = (f'<div id="ctubes-error" style="color:#d1242f;font-size:12px">'
                                       f"{_escape(change.error)}</div>")
            if not change.preview:
                self._sync_gui(change.design)  # put the rejected control back to the last good value
            return
        self.error_html.content = NO_ERROR_HTML
        tube, design = change.tube, change.design
        with self.server.atomic():
            self._update_meshes(tube)
            self._update_directrix(tube, design)
        self.server.flush()  # send now rather than at the end of viser's 1/60 s message window
        scene_s = time.perf_counter() - t0
        self.timings.append(UpdateTiming(change.revision, change.build_s, scene_s, change.preview, time.time()))
        # Metrics and the flat view run on their own threads, newest tube only: they never hold up the next edit.
        self._metrics_worker.submit(lambda: self._update_metrics(tube, change.revision, exact=not change.preview))
        if not change.preview:
            self._sync_gui(design)
            if self.flat_auto.value and self._opt_thread is None:
                self._flat_worker.submit(self._update_flat, delay=FLAT_VIEW_QUIET_S)

    def _update_metrics(self, tube, revision: int, exact: bool) -> None:
        t0 = time.perf_counter()
        self.metrics_html.content = metrics_markdown(live_metrics(tube, exact=exact), revision=revision)
        self.metrics_timings.append(time.perf_counter() - t0)
        self.metrics_revision = revision

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Wait until the metrics and flat-view threads have caught up (tests, scripts)."""
        return self._metrics_worker.wait_idle(timeout) and self._flat_worker.wait_idle(timeout)

    def _update_meshes(self, tube) -> None:
        buffers = _strip_buffers(tube.vertices, tube.closed_generatrix, getattr(tube, "edges", None))
        side = _strip_side(tube)
        flip = side == "front" and _faces_point_inward(tube.vertices, tube.directrix)
        topology = (tube.M, len(buffers), side, flip)
        if topology == self._topology:
            for handle, buf in zip(self._strip_handles, buffers, strict=True):
                handle.vertices = buf
            return
        for handle in self._strip_handles:
            handle.remove()
        faces = _strip_faces(tube.M, flip)
        self._strip_handles = [
            self.server.scene.add_mesh_simple(f"/tube/strip_{s}", buf, faces, color=strip_color(s), side=side,
                                              flat_shading=False, cast_shadow=False, receive_shadow=False)
            for s, buf in enumerate(buffers)]
        self._topology = topology

    def _update_directrix(self, tube, design: ExplorerDesign) -> None:
        X = _drawn_polyline(tube.directrix, DIRECTRIX_DRAW_SEGMENTS)
        segments = np.stack([X[:-1], X[1:]], axis=1)
        Q = np.asarray(design.control_points, dtype=np.float32)
        # Same sizes: replace the buffers in place (the page keeps its geometry objects); else re-create.
        if self._directrix_handle is not None and self._directrix_handle.points.shape == segments.shape:
            self._directrix_handle.points = segments
        else:
            self._directrix_handle = self.server.scene.add_line_segments(
                "/directrix", segments, (40, 40, 40), thickness=2.0, thickness_units="screen")
        if self._points_handle is not None and self._points_handle.points.shape == Q.shape:
            self._points_handle.points = Q
        else:
            self._points_handle = self.server.scene.add_point_cloud(
                "/control_points", Q, (220, 30, 30), point_size=0.012 * self._size, point_shape="circle",
                precision="float32")
        if len(self._gizmos) != len(Q):
            for g in self._gizmos:
                g.remove()
            self._gizmos = [self._add_gizmo(k, q) for k, q in enumerate(Q)]
            return
        self._syncing = True
        try:
            for k, (g, q) in enumerate(zip(self._gizmos, Q, strict=True)):
                if k != self._dragging:
                    g.position = tuple(float(v) for v in q)
        finally:
            self._syncing = False

    def _add_gizmo(self, k: int, q):
        g = self.server.scene.add_transform_controls(
            f"/handles/q{k}", scale=0.05 * self._size, disable_rotations=True, disable_sliders=True,
            depth_test=False, opacity=0.8,
            position=tuple(float(v) for v in q), visible=bool(self.show_handles.value))

        # An async handler runs on the event loop in arrival order; the work goes to one worker thread,
        # so start, updates and end are processed in order and the loop is never blocked by a build.
        @g.on_update
        async def _(event):
            if self._syncing or self._opt_thread is not None:
                return
            if event.phase == "start":
                self._edits.submit(self._drag_begin, k)
            elif event.phase == "update":
                with self._pending_lock:
                    self._pending = (k, np.array(event.target.position, dtype=float))
                self._edits.submit(self._drain_drag)
            elif event.phase == "end":
                self._edits.submit(self._drag_end)

        return g

    def _drag_begin(self, k: int) -> None:
        d = self.state.design
        self._dragging = k
        self._partners = images(d.control_points, k, **d.symmetry_args())

    def _drag_end(self) -> None:
        self._drain_drag()
        self._dragging = None
        self._partners = None
        self.state.commit_preview()

    def drag_to(self, k: int, position) -> None:
        """Move control point ``k`` as a drag does (a preview; :meth:`ExplorerState.commit_preview` ends it)."""
        with self._pending_lock:
            self._pending = (int(k), np.asarray(position, dtype=float))
        self._drain_drag()

    def _drain_drag(self) -> None:
        """Build the newest pending position only: older ones are dropped, so the view keeps up with the mouse."""
        with self._drag_worker:
            with self._pending_lock:
                item, self._pending = self._pending, None
            if item is None:
                return
            k, pos = item
            d = self.state.design
            Q = symmetric_move(d.control_points, k, pos, partners=self._partners, **d.symmetry_args())
            self.state.preview(control_points=Q)

    def _update_flat(self) -> None:
        try:
            tube = self.state.tube
            png = flat_view_png(tube.vertices, tube.closed_generatrix, getattr(tube, "edges", None))
        except (ValueError, FloatingPointError, ZeroDivisionError) as exc:
            self.files_html.content = f'<div style="color:#d1242f">flat view failed: {_escape(str(exc))}</div>'
            return
        from io import BytesIO

        from PIL import Image

        self.flat_image.image = np.asarray(Image.open(BytesIO(png)).convert("RGB"))

    def update_sheets(self) -> bool:
        """Lay the current tube out on sheets with ``ctubes.fabrication`` and show them (labels included)."""
        import base64

        self.sheets_html.content = '<div id="ctubes-sheets" data-state="running">laying out ...</div>'
        try:
            png, result, assembly = sheets_png(self.state.tube, self.base, assembly=True)
        except (CTubeError, OSError) as exc:
            self.sheets_html.content = (f'<div id="ctubes-sheets" data-state="failed" style="color:#d1242f;'
                                        f'font-size:12px">sheet layout failed: {_escape(str(exc))}</div>')
            return False
        data = base64.b64encode(png).decode("ascii")
        where = base64.b64encode(assembly).decode("ascii")
        summary = (f"{result.sheets} sheet(s), {result.segments} part(s) from {result.chains} chain(s) of "
                   f"{result.strips} strips; scroll sideways")
        self.sheets_html.content = (
            f'<div id="ctubes-sheets" data-state="done" data-sheets="{result.sheets}" style="font-size:12px">'
            f'{_escape(summary)}<div style="overflow-x:auto;border:1px solid #ddd;background:#fff">'
            f'<img alt="sheets" src="data:image/png;base64,{data}" style="height:300px;max-width:none"></div>'
            f'<div style="margin-top:4px">where each part goes:</div>'
            f'<img alt="assembly" src="data:image/png;base64,{where}" style="width:100%;border:1px solid #ddd">'
            f'</div>')
        return True

    # -- optimize ----------------------------------------------------------------------------------
    def make_stage(self):
        """The :class:`ctubes.optimize.Stage` for the page's stage, weights, symmetry and iteration limit."""
        try:
            from ctubes.optimize import Stage, Symmetry, Term
        except ImportError as exc:
            raise FeatureUnavailableError(f"optimization is not available: {exc}") from None
        d = self.state.design
        variables, _, args, _ = self._stage_spec(d.stage)
        network = d.kind == "line_network"
        terms = []
        for name, w in d.weights.items():
            if w <= 0:
                continue
            a = dict(args.get(name, {}))
            if network:
                _check_network_term(name, a)
            elif name == "closure_exact" and "shift" not in a and self.state.tube.closed_directrix:
                a["shift"] = int(closure_report(self.state.tube.vertices)["best_shift"])
            terms.append(Term(name, float(w), a))
        if not terms:
            raise FeatureUnavailableError("optimize: every term weight is 0; give at least one term a weight")
        symmetry = None
        if d.symmetry == "rotation":
            symmetry = Symmetry("rotation", order=int(d.symmetry_order), axis=d.symmetry_axis,
                                center=d.symmetry_center)
        elif d.symmetry == "mirror":
            symmetry = Symmetry("mirror", plane_normal=d.mirror_normal, center=d.symmetry_center)
        return Stage(name=d.stage, variables=variables, terms=terms, symmetry=symmetry,
                     max_iterations=int(self.max_iterations.value))

    def start_optimize(self) -> bool:
        """Run the current stage in the background; False (and a message in the page) if it cannot start."""
        if self._opt_thread is not None:
            return False
        kind = self.state.design.kind
        if kind in OPTIMIZE_UNAVAILABLE:
            self._set_optimize_status("unavailable", OPTIMIZE_UNAVAILABLE[kind])
            return False
        try:
            from ctubes.optimize import optimize
            stage = self.make_stage()
            params = tube_params(self.state.design)
            if "plane_normals" in stage.variables and params.plane_normals is None:
                params = params.replace(plane_normals=np.array(self.state.tube.plane_normals))
            if "apex" in stage.variables and params.apex is None:
                params = params.replace(apex=np.ones(params.M))
        except (ImportError, CTubeError) as exc:
            self._set_optimize_status("failed", str(exc))
            return False
        self._stop_opt.clear()
        self.objective_history.clear()
        self.optimize_button.disabled = True
        self.stop_button.disabled = False
        self._set_optimize_status("running", f"stage {stage.name}: compiling ...")
        self._opt_thread = threading.Thread(target=self._run_optimize, args=(optimize, params, stage),
                                            name="ctubes-explorer-optimize", daemon=True)
        self._opt_thread.start()
        return True

    def _run_optimize(self, optimize, params, stage) -> None:
        start = self.state.design
        every = max(1, int(self.update_every.value))

        def callback(iteration, p, info):
            objective = float(info.get("objective", np.nan)) if isinstance(info, dict) else np.nan
            self.objective_history.append(objective)
            if iteration % every == 0:
                with contextlib.suppress(CTubeError):
                    self.state.preview(from_tube_params(p, start))
                self._set_optimize_status("running", f"iteration {iteration}: objective {objective:.6g}")
            return self._stop_opt.is_set()

        try:
            result = optimize(params, stage, callback=callback, progress=False)
            self.state.preview(from_tube_params(result.params, start))
            self.state.commit_preview()
            self._set_optimize_status(result.status, f"{result.status} after {result.iterations} iterations: "
                                      f"objective {result.objective:.6g} ({result.time_s:.1f} s)")
        except Exception as exc:  # noqa: BLE001  (the server must survive a failing optimization)
            self.state.commit_preview()
            self._set_optimize_status("failed", f"{type(exc).__name__}: {exc}")
        finally:
            self._opt_thread = None
            self.optimize_button.disabled = False
            self.stop_button.disabled = True
            if self.flat_auto.value:
                self._flat_worker.submit(self._update_flat)

    def _set_optimize_status(self, status: str, text: str) -> None:
        self.optimize_status = status
        color = {"failed": "#d1242f", "running": "#0969da", "unavailable": "#888"}.get(status, "#1a7f37")
        self.optimize_html.content = (f'<div id="ctubes-optimize" data-status="{status}" '
                                      f'style="color:{color};font-size:12px">{_escape(text)}</div>')

    # -- files -------------------------------------------------------------------------------------
    def _files_message(self, text: str, ok: bool = True) -> None:
        color = "#1a7f37" if ok else "#d1242f"
        self.files_html.content = (f'<div id="ctubes-files" data-ok="{str(ok).lower()}" '
                                   f'style="color:{color};font-size:12px">{_escape(text)}</div>')

    def save(self, path=None) -> Path | None:
        """Write the design file (the TOML the CLI reads); the path defaults to the page's field."""
        path = Path(path or self.save_path.value)
        try:
            save_design(self.state.design, path, self.base)
        except (CTubeError, OSError) as exc:
            self._files_message(f"save failed: {exc}", ok=False)
            return None
        self.last_saved = path
        self._files_message(f"saved {path}")
        return path

    def export(self, out_dir=None) -> dict | None:
        """Write the fabrication files; the folder defaults to the page's field."""
        out_dir = Path(out_dir or self.export_dir.value)
        try:
            files = export_fabrication(self.state.tube, out_dir, self.base)
        except (CTubeError, OSError) as exc:
            self._files_message(f"export failed: {exc}", ok=False)
            return None
        self.last_export = files
        self._files_message(f"exported {len(files)} files to {out_dir}")
        return files

    def _download_design(self, client) -> None:
        try:
            text = design_text(self.state.design, self.base)
        except CTubeError as exc:
            self._files_message(f"download failed: {exc}", ok=False)
            return
        if client is not None:
            client.send_file_download(f"{self.state.design.name}.toml", text.encode("utf-8"),
                                      save_immediately=True)

    def _download_export(self, client) -> None:
        files = self.export()
        if files and client is not None:
            client.send_file_download(f"{self.state.design.name}-fabrication.zip", zip_files(files),
                                      save_immediately=True)

    def _download_snapshot(self, client) -> None:
        if client is not None:
            html = snapshot_html(self.state.tube, title=self.state.design.name)
            client.send_file_download(f"{self.state.design.name}.html", html.encode("utf-8"),
                                      save_immediately=True)


def _check_network_term(name: str, args: dict) -> None:
    """Refuse a term that would measure a line network's vertices as a polygon's strips (see NETWORK_TERMS)."""
    if name not in NETWORK_TERMS:
        raise FeatureUnavailableError(
            f"optimize: term {name!r} measures the strips of a polygon generatrix, not of this line network; "
            f"set its weight to 0 (terms for line networks: {', '.join(NETWORK_TERMS)})")
    if int(args.get("shift", 0)) != 0:
        raise FeatureUnavailableError(f"optimize: {name}.shift = {args['shift']} matches graph vertex i with "
                                      f"i + shift, which is no symmetry of the graph; expected 0")


def _feature_note(d: ExplorerDesign) -> str:
    """The note above the generatrix controls for a line network or a double cone-net (empty for a tube)."""
    if d.kind == "line_network":
        E = len(d.edges)
        degree = int(np.bincount(np.asarray(d.edges).ravel(), minlength=d.N).max())
        text = (f"Line-network generatrix (Fig. 20): {d.N} vertices, {E} edges, one strip per edge, up to "
                f"{degree} strips per gluing curve. ")
        if d.network_preset is not None:
            text += "sides rebuilds the hollow-beam preset; radius scales it."
        else:
            text += "sides is off (the graph is given by points and edges); radius scales it."
    elif d.kind == "cone_net":
        text = (f"Double cone-net (Appendix D): {d.N} apices; the cross-section lies on the axes towards them and "
                f"the planes contain the axes, so sides, rotation and plane normals are off; radius scales "
                f"the lengths.")
    else:
        return '<div id="ctubes-feature"></div>'
    return (f'<div id="ctubes-feature" data-kind="{d.kind}" style="font-size:12px;color:#555">'
            f"{_escape(text)}</div>")


def _warm_up(M: int, N: int) -> None:
    from ctubes.explorer.pipeline import warm_up

    with contextlib.suppress(Exception):  # only a speed-up; a failure here must not reach the user
        warm_up(M, N)


def _guarded(fn, value) -> None:
    try:
        fn(value)
    except Exception as exc:  # noqa: BLE001  (an unexpected failure in one edit must not stop the edit worker)
        print(f"ctubes explorer: edit failed: {type(exc).__name__}: {exc}", flush=True)


def _escape(text: str) -> str:
    import html

    return html.escape(text)


def resolve_design(source=None):
    """An :class:`ExplorerDesign` and the design file (or None) from what the CLI passes.

    Parameters
    ----------
    source : None, str, Path, ExplorerDesign, ctubes.design.Design or ctubes.optimize.TubeParams
        A design file, a gallery example name, a built-in curve name (``trefoil``), or a
        design object; None gives the trefoil.

    Returns
    -------
    (ExplorerDesign, ctubes.design.Design or None)
    """
    if source is None:
        return example_design("trefoil", K=18, M=199, radius=0.3), None
    if isinstance(source, ExplorerDesign):
        return source, None
    if hasattr(source, "control_points") and hasattr(source, "profile"):
        return _from_params(source, "design"), None
    if hasattr(source, "doc") and hasattr(source, "stages"):
        return _from_design_file(source), source
    from ctubes.core.curves import CURVES

    text = str(source)
    if text in CURVES and not Path(text).is_file():
        return example_design(text, K=18, M=199), None
    try:
        from ctubes.design import load_design
    except ImportError as exc:
        raise FeatureUnavailableError(f"design files are not available ({exc}); pass a curve name") from None
    _refuse_tube_network(text)
    base = load_design(text)
    return _from_design_file(base), base


def _refuse_tube_network(source: str) -> None:
    """Raise :class:`TubeNetworkDesignError` for a ``[network]`` design (Fig. 21): the explorer edits one tube."""
    try:
        from ctubes.design.network import is_network_design
    except ImportError:
        return
    if not is_network_design(source):
        return
    raise TubeNetworkDesignError(
        f"{source}: this is a network of tubes between connectors (a [network] table, Fig. 21); the explorer "
        f"edits single tubes. Run `ctubes run {source}` to optimize the network and write its outputs "
        f"(`ctubes check {source}` validates it), or `ctubes explore {source} --snapshot network.html` to look "
        f"at it in 3D.")


def _from_params(params, name: str) -> ExplorerDesign:
    prof = np.asarray(params.profile, dtype=float)
    radius = profile_radius(prof)
    like = ExplorerDesign(control_points=params.control_points, closed=params.closed, M=params.M,
                          sides=len(prof) if params.closed_generatrix else 2, radius=radius, name=name)
    regular = like.profile()
    if not (regular.shape == prof.shape and np.allclose(regular, prof, atol=1e-12 * max(radius, 1e-300))):
        like = like.replace(sides=min(max(len(prof), 2), 24), profile_points=prof,
                            profile_closed=bool(params.closed_generatrix))
    return from_tube_params(params, like)


def _from_design_file(base) -> ExplorerDesign:
    from ctubes.design import tube_params as design_tube_params

    params = design_tube_params(base)
    d = _from_params(params, base.name)
    g = base.doc.get("generatrix", {})
    if g.get("kind") == "regular":
        d = d.replace(sides=int(g["sides"]), radius=float(g["circumradius"]) * float(g.get("scale", 1.0)))
    if g.get("kind") == "line_network":
        d = _with_network(d, base)
    if base.doc.get("cone_net") is not None:
        d = _with_cone_net(d, base.doc)
    s = base.doc.get("symmetry")
    if s:
        d = d.replace(symmetry=s["kind"], symmetry_order=max(2, int(s.get("order") or 2)),
                      symmetry_axis=tuple(s.get("axis", (0.0, 0.0, 1.0))),
                      symmetry_center=tuple(s.get("center", (0.0, 0.0, 0.0))),
                      mirror_normal=tuple(s.get("plane_normal", (1.0, 0.0, 0.0))))
    t = base.doc.get("tube", {})
    if float(t.get("apex", 1.0)) != 1.0 and d.apex_mode == "custom" and np.allclose(d.apex, d.apex[0]):
        d = d.replace(apex_mode="constant", apex_value=float(d.apex[0]), apex=None)
    if base.stages:
        d = d.replace(stage=base.stages[0].get("name") or "stage-1")
    return d


def _with_network(d: ExplorerDesign, base) -> ExplorerDesign:
    """The graph of a ``kind = "line_network"`` generatrix (Fig. 20); ``profile_points`` already holds its vertices."""
    from ctubes.design.build import network_generatrix

    g = base.doc["generatrix"]
    _, edges = network_generatrix(base)
    if g.get("preset") == "hollow_beam":
        preset = {"preset": "hollow_beam", "outer": float(g["outer"]), "inner": float(g["inner"]),
                  "supports": str(g["supports"]), "phase": float(g["phase"])}
        return d.replace(edges=edges, network_preset=preset, sides=int(g["sides"]))
    return d.replace(edges=edges)


def _with_cone_net(d: ExplorerDesign, doc: dict) -> ExplorerDesign:
    """A double cone-net (Appendix D): apices and lengths from ``[cone_net]``; its planes come from the apices."""
    from ctubes.variants.conenets import homogeneous_apices

    c = doc["cone_net"]
    lengths = np.asarray(c["lengths"], dtype=float)
    # The file's planes and profile do not enter the cone-net's construction (as in ctubes.runs.features).
    return d.replace(cone_apices=homogeneous_apices(c["apices"]), cone_lengths=lengths,
                     radius=float(np.abs(lengths).mean()), profile_points=None, sides=len(lengths),
                     profile_closed=bool(doc["generatrix"]["closed"]), normal_mode="bisector", plane_normals=None)


def start(design=None, host: str = "127.0.0.1", port: int = 0, open_browser: bool = False, out_dir=".",
          verbose: bool = False, warm_up: bool = False) -> ExplorerServer:
    """Start the explorer and return at once.

    Parameters
    ----------
    design : see :func:`resolve_design`
    host : str
        127.0.0.1 by default: the page is local.
    port : int
        0 picks a free port; read it back from ``.url``.
    open_browser : bool
        Open the page in the default browser.
    out_dir : str or Path
        Default folder of Save and Export.
    warm_up : bool
        Compile the construction kernel for neighbouring sizes on a background thread
        (:func:`ctubes.explorer.pipeline.warm_up`); :func:`serve` turns it on.

    Returns
    -------
    ExplorerServer
        Call ``.stop()`` when done (or use it as a context manager).
    """
    explorer_design, base = resolve_design(design)
    server = ExplorerServer(explorer_design, host=host, port=port, base=base, out_dir=out_dir, verbose=verbose,
                            warm_up=warm_up)
    if open_browser:
        webbrowser.open(server.url)
    return server


def serve(design_or_params=None, host: str = "127.0.0.1", port: int = 0, open_browser: bool = False,
          out_dir=".") -> None:
    """Start the explorer, print its URL and block until Ctrl-C.

    Parameters are those of :func:`start`. Returns after Ctrl-C, with the server stopped.
    """
    server = start(design_or_params, host=host, port=port, open_browser=open_browser, out_dir=out_dir, warm_up=True)
    print(f"ctubes explorer: {server.url}  (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
