"""The viser page: 3D tube, draggable control points, controls, live metrics, optimize, flat view, files.

:func:`start` returns a running :class:`ExplorerServer` (``.url``, ``.state``,
``.stop()``); :func:`serve` prints the URL and blocks until Ctrl-C. The page is
served on 127.0.0.1 at a free port unless told otherwise.

The per-update path is: a control's callback -> :meth:`ExplorerState.apply` (or
``preview`` while dragging) -> one jitted construction -> the strip meshes'
vertex buffers replaced in place (same topology) in one atomic batch -> metrics.
Drag events are coalesced: while one update runs, only the newest pending
position is kept, so the view never lags behind the mouse by more than one update.

This module wires the parts, each in its own module: :mod:`.panels` (the controls' layout and messages),
:mod:`.scene` (meshes, directrix, gizmos, lights), :mod:`.drag` (dragging a control point),
:mod:`.workers` (the edit queue, background workers, the optimize thread), :mod:`.stages` (what Optimize
runs), :mod:`.outputs` (flat view, sheets, Save, Export, downloads) and :mod:`.resolve` (what a page starts
from).
"""

from __future__ import annotations

import contextlib
import threading
import time
import webbrowser
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ctubes.design.model import Design
from ctubes.errors import CTubeError
from ctubes.explorer.design import Page, number_value
from ctubes.explorer.drag import DragController
from ctubes.explorer.edits import (
    select_stage,
    with_apex_mode,
    with_K,
    with_M,
    with_max_iterations,
    with_sides,
    with_symmetry,
    with_term_args,
    with_tube_params,
    with_weight,
)
from ctubes.explorer.live_metrics import live_metrics, metrics_markdown
from ctubes.explorer.outputs import PageOutputs
from ctubes.explorer.panels import Panels
from ctubes.explorer.pipeline import build
from ctubes.explorer.resolve import resolve_design
from ctubes.explorer.scene import TubeScene
from ctubes.explorer.stages import (
    OPTIMIZE_UNAVAILABLE,
    default_term_args,
    inactive_terms,
    make_stage,
    optimize_params,
    parse_term_args,
    stage_names,
)
from ctubes.explorer.state import Change, ExplorerState
from ctubes.explorer.workers import EchoGuard, EditQueue, LatestWorker, OptimizeRun, start_warm_up

__all__ = ["ExplorerServer", "UpdateTiming", "WARM_SIDES", "resolve_design", "serve", "start", "warm_sides"]

#: The flat view is redrawn once a control has rested this long, s (at M = 2000 it costs ~110 ms of CPU, which a
#: dragged slider would otherwise spend on every value while the browser needs the cores to draw).
FLAT_VIEW_QUIET_S = 0.25

#: The warm-up compiles only once the page has sent no input for this long, s (see ExplorerServer._quiet_pause).
WARM_UP_QUIET_S = 0.5

#: Shortest interval between live-metric refreshes, seconds: each one re-renders the page's panel. The newest
#: tube's metrics always follow (at the end of the interval).
METRICS_INTERVAL = 0.25


@dataclass
class UpdateTiming:
    """Server-side cost of one update, seconds: construction and scene update (mesh buffers sent).

    ``sent_at`` is the wall-clock time (``time.time()``) the mesh messages were flushed to the page;
    ``server_s`` the time from the page's input reaching the server (its handler running) to that flush,
    the server leg of issue 13's latency target (None for an update no input of the page caused).
    """

    revision: int
    build_s: float
    scene_s: float
    preview: bool
    sent_at: float = 0.0
    server_s: float | None = None


class ExplorerServer:
    """A running explorer.

    Parameters
    ----------
    design : ctubes.design.model.Design or ctubes.explorer.design.Page
        The page's Design (:func:`ctubes.explorer.design.page_design`), the single source of truth of what the
        page shows, what Optimize runs and what Save writes.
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
    panels : Panels
        The controls; each is also an attribute of the server (``server.radius``).
    scene : TubeScene
    drag : DragController
    optimizer : OptimizeRun
    outputs : PageOutputs
    """

    def __init__(self, design: Design | Page, host: str = "127.0.0.1", port: int = 0, base=None,
                 out_dir=".", verbose: bool = False, warm_up: bool = False):
        import viser

        self.state = ExplorerState(design)
        # A Design given without its file is its own file: its stages are the ones the dropdown offers.
        self.base = base if base is not None or not self.state.design.stages else self.state.design
        self.out_dir = Path(out_dir)
        self.timings: deque[UpdateTiming] = deque(maxlen=1000)
        self.metrics_timings: deque[float] = deque(maxlen=1000)
        self.metrics_revision = -1
        self.optimize_status = "idle"
        self.verbose = verbose
        self._echo = EchoGuard()
        self._edits = EditQueue()
        self._metrics_worker = LatestWorker("ctubes-explorer-metrics", min_interval=METRICS_INTERVAL)
        self._flat_worker = LatestWorker("ctubes-explorer-flat")
        self.optimizer = OptimizeRun(self.state, self._set_optimize_status, self._optimize_finished)
        self._received: float | None = None  # when the input being applied reached the server (monotonic)
        self._last_input = -np.inf  # the latest of them
        self.drag = DragController(self.state, self._edits,
                                   ignore=lambda: self._echo.active or self.optimizer.running,
                                   on_input=self._input_received)
        with self._quiet():  # viser prints a banner; serve() prints the one line the user needs
            self.server = viser.ViserServer(host=host, port=port, label="ctubes explorer", verbose=verbose)
        self.host = host
        self.port = int(self.server.get_port())
        self.url = f"http://{host}:{self.port}"
        d = self.state.page
        size = float(np.linalg.norm(np.ptp(d.control_points, axis=0))) or 1.0
        self.scene = TubeScene(self.server.scene, size, self._echo, self.drag.on_gizmo)
        self.scene.set_lighting("fast")
        self.panels = Panels(self.server.gui, d, stage_names(self.base, d.kind), self.out_dir, size)
        self.outputs = PageOutputs(self.state, self.panels, self.base)
        if d.stage_spec is None or d.stage != self.panels.stage.value or not d.view.term_args:
            self._apply_stage_weights(self.panels.stage.value, record=False)
        self._show_inactive_terms()
        status = self.panels.disable_for_kind(d)
        if status is not None:
            self._set_optimize_status(*status)
        self._wire_controls()
        with self.state._lock:
            self._render(Change(self.state.page, self.state.tube, None, 0, False, self.state.build_s))
            self.state.subscribe(self._render)
        self.scene.set_camera_default(self.server.initial_camera, self.state.tube.directrix)
        self._warm_thread = None
        self._warm_lock = threading.Lock()  # stop() must see a warm-up thread that has started, or none starts
        self._stopping = threading.Event()  # stop(): the warm-up ends before its next compilation
        if warm_up:
            # Warm the kernels of the common shapes (sides 3-8 at this M) once a page has opened.
            self.server.on_client_connect(lambda _client: self._start_warm_up())

    def __getattr__(self, name: str):
        # The controls are reachable as the server's attributes (``server.radius.value``) for scripts and tests.
        panels = self.__dict__.get("panels")
        if panels is None or name.startswith("__"):
            raise AttributeError(name)
        try:
            return getattr(panels, name)
        except AttributeError:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}") from None

    # -- lifecycle ---------------------------------------------------------------------------------
    def _start_warm_up(self) -> None:
        with self._warm_lock:  # a page connecting while stop() runs: no warm-up that stop() would not wait for
            if self._warm_thread is None and not self._stopping.is_set():
                d = self.state.page
                pause = self._quiet_pause
                self._warm_thread = start_warm_up(d.M, d.N, pause=pause,
                                                  then=lambda: warm_sides(self.state.design, pause=pause))

    def _quiet_pause(self, quiet_s: float = WARM_UP_QUIET_S, longest_s: float = 30.0) -> None:
        # The warm-up gives way to the page: it compiles only once no input has arrived for quiet_s seconds
        # (compiling holds a core, and the GIL while tracing), or after longest_s of continuous editing.
        # Once the server stops it ends instead (start_warm_up's thread swallows the error): stop() then waits for
        # one compilation at most, not for the rest of the sizes and side counts.
        deadline = time.monotonic() + longest_s
        while time.monotonic() - self._last_input < quiet_s and time.monotonic() < deadline:
            if self._stopping.is_set():
                break
            time.sleep(quiet_s / 4)
        if self._stopping.is_set():
            raise RuntimeError("explorer stopping: warm-up abandoned")

    def stop(self) -> None:
        """Stop a running optimization and the server."""
        self._stopping.set()
        deadline = time.monotonic() + 10.0  # one budget for the workers below, not ten seconds each

        def left() -> float:
            return max(0.1, deadline - time.monotonic())

        self.optimizer.stop(timeout=left())
        with self._warm_lock:
            warm = self._warm_thread
        if warm is not None:
            warm.join(timeout=120)  # XLA aborts the process if it exits mid-compilation
        self._edits.shutdown()
        self._metrics_worker.stop(timeout=left())
        self._flat_worker.stop(timeout=left())
        # viser's stop() waits up to 6 s for its event loop to tear down the connections a browser left open, every
        # time a page has been connected (Ctrl-C on `ctubes explore` took 6 s to return): nothing of ours runs there
        # any more, so give it a second and let its daemon threads finish on their own.
        with self._quiet():
            stopper = threading.Thread(target=self.server.stop, name="ctubes-explorer-viser-stop", daemon=True)
            stopper.start()
            stopper.join(timeout=1.5)

    def _quiet(self):
        import io

        return contextlib.nullcontext() if self.verbose else contextlib.redirect_stdout(io.StringIO())

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    # -- controls ----------------------------------------------------------------------------------
    def _wire_controls(self) -> None:
        p, state, edits = self.panels, self.state, self._edits

        locked = {id(h) for h in p.design_controls()}

        def on(handle, fn):
            # Async: runs on the event loop in arrival order and hands the edit to the one edit worker, so
            # quick slider moves are applied in order. Events without a client are the server's own syncs.
            @handle.on_update
            async def _(event):
                if event.client is None or self._echo.active:
                    return
                if self.optimizer.running and id(handle) in locked:
                    edits.submit_guarded(lambda _v: self._refuse_locked(handle.label), None)
                    return
                arrived = time.monotonic()
                edits.submit_guarded(lambda v: self._merged(handle.label, fn, v, arrived), event.target.value)

        def click(button, fn):
            @button.on_click
            def _(event):
                if self.optimizer.running and id(button) in locked:
                    edits.submit_guarded(lambda _v: self._refuse_locked(button.label), None)
                    return
                edits.submit_guarded(lambda _v: fn(), None)

        click(p.undo_button, state.undo)
        click(p.redo_button, state.redo)
        on(p.sides, lambda v: state.apply(lambda d: with_sides(d, v)))
        on(p.radius, lambda v: state.apply(radius=number_value(v)))
        on(p.theta, lambda v: state.apply(theta=number_value(v)))
        on(p.K, lambda v: state.apply(lambda d: with_K(d, v)))
        on(p.M, lambda v: state.apply(lambda d: with_M(d, v)))
        on(p.apex_mode, lambda v: state.apply(lambda d: with_apex_mode(d, v, number_value(p.apex_value.value))))
        on(p.apex_value, lambda v: state.apply(apex_value=number_value(v)))
        on(p.normal_mode, lambda v: state.apply(normal_mode=v))
        on(p.symmetry, lambda v: state.apply(lambda d: with_symmetry(d, v, p.symmetry_order.value)))
        on(p.symmetry_order, lambda v: state.apply(symmetry_order=v))
        on(p.stage, lambda v: self._apply_stage_weights(v))
        on(p.max_iterations, lambda v: state.apply_page(lambda page: with_max_iterations(page, v)))
        on(p.show_handles, lambda v: self.scene.set_handles_visible(bool(v)))
        on(p.lighting, lambda v: self.scene.set_lighting(v))
        for name, handle in p.weights.items():
            on(handle, lambda v, name=name: state.apply_page(lambda page: with_weight(page, name, number_value(v))))
        for name, handle in p.term_args.items():
            on(handle, lambda v, name=name: state.apply_page(
                lambda page: with_term_args(page, name, parse_term_args(name, v))))
        p.optimize_button.on_click(lambda _: self.start_optimize())
        p.stop_button.on_click(lambda _: self.optimizer.cancel())
        p.flat_refresh.on_click(lambda _: self._flat_worker.submit(self.outputs.update_flat))
        # The layout runs on its own thread (a minute at M = 2000): the flat view and edits go on meanwhile.
        p.sheets_button.on_click(lambda _: threading.Thread(target=self.update_sheets, name="ctubes-explorer-sheets",
                                                            daemon=True).start())
        p.sheets_cancel.on_click(lambda _: self.outputs.cancel_sheets())
        p.save_button.on_click(lambda _: self.save())
        p.export_button.on_click(lambda _: self.export())
        p.download_design.on_click(lambda e: self.outputs.download_design(e.client))
        p.download_export.on_click(lambda e: self.outputs.download_export(e.client))
        p.download_snapshot.on_click(lambda e: self.outputs.download_snapshot(e.client))

    def _merged(self, key: str, fn, value, arrived: float | None = None) -> None:
        # viser sends a slider's every value while it is dragged and no "end": quick successive values of one
        # control make one undo step (ExplorerState.merging), timed by their arrival, not by when they applied.
        self._input_received(arrived)
        try:
            with self.state.merging(key, at=arrived):
                fn(value)
        finally:
            self._received = None

    def _input_received(self, received: float | None) -> None:
        self._received = received
        if received is not None:
            self._last_input = max(self._last_input, received)

    def _refuse_locked(self, label: str) -> None:
        """An edit that came in while optimizing: refused, and the control shows the state again (bug C)."""
        self.panels.show_error(f"{label}: the design is locked while the optimization runs; press Stop to edit")
        self._sync_gui(self.state.page)

    def _show_inactive_terms(self) -> None:
        spec = self.state.page.stage_spec
        self.panels.show_inactive_terms(inactive_terms([] if spec is None else spec.variables))

    def _apply_stage_weights(self, name: str, record: bool = True) -> None:
        """Select stage ``name`` (its weights, arguments and iteration limit), as one undo step if ``record``."""
        with self.state._lock:
            defaults = default_term_args(self.state.page, self.state.tube)
            page = select_stage(self.state.page, name, self.base, defaults, boxes=tuple(self.panels.term_args))
            if record:
                self.state.apply(page)
            else:
                self.state.set_page(page)
                self._sync_gui(page)
        self._show_inactive_terms()

    def _sync_gui(self, d: Page) -> None:
        with self._echo:
            self.panels.sync(d, self.state.can_undo, self.state.can_redo)

    def _set_lighting(self, name: str) -> None:
        self.scene.set_lighting(name)

    # -- updates -----------------------------------------------------------------------------------
    def _render(self, change: Change) -> None:
        t0 = time.perf_counter()
        if change.error is not None:
            self.panels.show_error(change.error)
            if not change.preview:
                self._sync_gui(change.page)  # put the rejected control back to the last good value
            return
        self.panels.show_error(None)
        tube, design = change.tube, change.page
        with self.server.atomic():
            self.scene.update(tube, design.control_points, self.drag.dragging)
        self.server.flush()  # send now rather than at the end of viser's 1/60 s message window
        scene_s = time.perf_counter() - t0
        received, self._received = self._received, None
        server_s = None if received is None else time.monotonic() - received
        self.timings.append(UpdateTiming(change.revision, change.build_s, scene_s, change.preview, time.time(),
                                         server_s))
        # Metrics and the flat view run on their own threads, newest tube only: they never hold up the next edit.
        self._metrics_worker.submit(lambda: self._update_metrics(tube, change.revision, exact=not change.preview))
        if not change.preview:
            self._sync_gui(design)
            if self.panels.flat_auto.value and not self.optimizer.running:
                self._flat_worker.submit(self.outputs.update_flat, delay=FLAT_VIEW_QUIET_S)

    def _update_metrics(self, tube, revision: int, exact: bool) -> None:
        t0 = time.perf_counter()
        self.panels.metrics_html.content = metrics_markdown(live_metrics(tube, exact=exact), revision=revision)
        self.metrics_timings.append(time.perf_counter() - t0)
        self.metrics_revision = revision

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Wait until the edits received so far have been applied and the metrics and flat-view threads have
        caught up (tests, scripts); False if one of them is still busy after ``timeout`` seconds."""
        return (self._edits.wait_idle(timeout) and self._metrics_worker.wait_idle(timeout)
                and self._flat_worker.wait_idle(timeout))

    def drag_to(self, k: int, position) -> None:
        """Move control point ``k`` as a drag does (a preview; :meth:`ExplorerState.commit_preview` ends it)."""
        self.drag.move(k, position)

    # -- optimize ----------------------------------------------------------------------------------
    def make_stage(self):
        """The :class:`ctubes.optimize.Stage` for the page's stage, weights, symmetry and iteration limit."""
        page = self.state.page
        return make_stage(page, self.state.tube, self.base, int(page.max_iterations))

    def start_optimize(self) -> bool:
        """Run the current stage in the background; False (and a message in the page) if it cannot start."""
        if self.optimizer.running:
            return False
        kind = self.state.page.kind
        if kind in OPTIMIZE_UNAVAILABLE:
            self._set_optimize_status("unavailable", OPTIMIZE_UNAVAILABLE[kind])
            return False
        try:
            from ctubes.optimize import optimize
            stage = self.make_stage()
            params = optimize_params(self.state.page, self.state.tube, stage)
        except (ImportError, CTubeError) as exc:
            self._set_optimize_status("failed", str(exc))
            return False
        self.panels.optimize_button.disabled = True
        self.panels.stop_button.disabled = False
        self.panels.lock_design(True)
        start = self.state.design
        self.optimizer.start(optimize, params, stage, every=int(self.panels.update_every.value),
                             to_design=lambda p: with_tube_params(start, p))
        return True

    def _optimize_finished(self) -> None:
        self.panels.optimize_button.disabled = False
        self.panels.stop_button.disabled = True
        self.panels.lock_design(False, self.state.can_undo, self.state.can_redo)
        if self.panels.flat_auto.value:
            self._flat_worker.submit(self.outputs.update_flat)

    def _set_optimize_status(self, status: str, text: str) -> None:
        self.optimize_status = status
        self.panels.show_optimize_status(status, text)

    # -- files -------------------------------------------------------------------------------------
    def save(self, path=None) -> Path | None:
        """Write the design file (the TOML the CLI reads); the path defaults to the page's field."""
        return self.outputs.save(path)

    def export(self, out_dir=None) -> dict | None:
        """Write the fabrication files; the folder defaults to the page's field."""
        return self.outputs.export(out_dir)

    def update_sheets(self) -> bool:
        """Lay the current tube out on sheets with ``ctubes.fabrication`` and show them (labels included)."""
        return self.outputs.update_sheets()

    @property
    def last_saved(self) -> Path | None:
        return self.outputs.last_saved

    @property
    def last_export(self) -> dict | None:
        return self.outputs.last_export

    # -- the parts' state under the names scripts and tests know ---------------------------------------
    @property
    def objective_history(self) -> list[float]:
        return self.optimizer.objective_history

    @objective_history.setter
    def objective_history(self, history: list[float]) -> None:
        self.optimizer.objective_history = history

    @property
    def _opt_thread(self):
        return self.optimizer.thread

    @property
    def _stop_opt(self):
        return self.optimizer.stop_event

    @property
    def _size(self) -> float:
        return self.scene.size

    @property
    def _strip_handles(self) -> list:
        return self.scene.strip_handles

    @property
    def _topology(self):
        return self.scene.topology

    @property
    def _hemisphere(self):
        return self.scene.hemisphere

    @property
    def _dragging(self) -> int | None:
        return self.drag.dragging

    @_dragging.setter
    def _dragging(self, k: int | None) -> None:
        self.drag.dragging = k

    @property
    def _partners(self):
        return self.drag.partners

    @_partners.setter
    def _partners(self, partners) -> None:
        self.drag.partners = partners


#: Generatrix sides warmed when a page opens (issue 13): a change among them compiles nothing afterwards.
WARM_SIDES = range(3, 9)


def warm_sides(design: Design, sides=WARM_SIDES, pause=None) -> None:
    """Build ``design`` with each side count and compute its live metrics once, off the page's threads.

    The kernel is bucketed (``pipeline.warm_up``), but the metrics run jnp operations eagerly, each compiled
    for the exact number of generatrix vertices on first use: without this a first change to 5 sides cost
    a few dozen compilations on the metrics thread. ``pause()``, if given, is called before each side count.
    """
    if Page(design).kind != "tube":
        return
    for n in sides:
        if pause is not None:
            pause()
        with contextlib.suppress(CTubeError):
            tube = build(with_sides(design, n)).tube
            live_metrics(tube, exact=True)
            live_metrics(tube, exact=False)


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
    try:  # the print too: a Ctrl-C right after the URL appears can still land inside it
        print(f"ctubes explorer: {server.url}  (Ctrl-C to stop)", flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
