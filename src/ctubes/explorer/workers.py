"""The explorer's threads: the one edit queue, newest-job-only workers, the optimize run and the warm-up.

Nothing here knows the page: the server hands these objects plain callables and reads their state back.

>>> flag = EchoGuard()
>>> with flag:
...     flag.active
True
>>> flag.active
False
"""

from __future__ import annotations

import contextlib
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ctubes.errors import CTubeError

__all__ = ["EchoGuard", "EditQueue", "LatestWorker", "OptimizeRun", "start_warm_up"]


class EchoGuard:
    """Set while the server writes to the page itself (control values, gizmo positions).

    The page's handlers return at once while it is set, so the server's own writes are not taken for edits.
    """

    def __init__(self):
        self.active = False

    def __enter__(self):
        self.active = True
        return self

    def __exit__(self, *exc):
        self.active = False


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

    def stop(self, timeout: float = 10.0) -> None:
        with self._cv:
            self._stopped = True
            self._cv.notify_all()
        self._thread.join(timeout=timeout)


class EditQueue:
    """Every edit from the page (controls, drags, undo/redo) runs on this one thread, in arrival order."""

    def __init__(self):
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ctubes-explorer-edits")

    def submit(self, fn, *args) -> None:
        """Queue ``fn(*args)``."""
        self._pool.submit(fn, *args)

    def submit_guarded(self, fn, value) -> None:
        """Queue ``fn(value)``; a failure is printed and the queue goes on."""
        self._pool.submit(_guarded, fn, value)

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Wait until every edit queued so far has run; False after ``timeout`` seconds (or once shut down).

        Not from the edit thread itself (it would wait for its own marker).
        """
        try:
            self._pool.submit(lambda: None).result(timeout)
        except (TimeoutError, RuntimeError):
            return False
        return True

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def _guarded(fn, value) -> None:
    try:
        fn(value)
    except Exception as exc:  # noqa: BLE001  (an unexpected failure in one edit must not stop the edit worker)
        print(f"ctubes explorer: edit failed: {type(exc).__name__}: {exc}", flush=True)


#: One optimization compiles or iterates at a time in this process: a run started while an abandoned one still
#: compiles waits for it (its thread ends at its first iteration), so that quick Optimize/Stop clicks do not pile
#: up concurrent compilations, each holding a core and hundreds of MB.
_OPTIMIZE_SLOT = threading.Lock()


class _Run:
    """One optimization's flags: ``stop`` asks its thread to end, ``abandoned`` means its results are ignored.

    ``lock`` orders the run's previews against Stop, so nothing of an abandoned run reaches the state.
    """

    def __init__(self):
        self.stop = threading.Event()
        self.abandoned = False
        self.iterations = 0
        self.lock = threading.Lock()


class OptimizeRun:
    """One optimization at a time on a background thread, with a stop flag and the objective's history.

    Stop takes effect at once in every phase (issue 13 bug F): compiling cannot be interrupted, so
    :meth:`cancel` abandons the run instead; its thread (a daemon) ends at its next iteration or when its
    compilation is done, and nothing it computes after the cancel reaches the state. The previews shown so
    far become one undo step.

    Parameters
    ----------
    state : ExplorerState
        Receives a preview every ``every`` iterations and the result, committed as one undo step.
    set_status : callable ``(status, text)``
        Shows the run's progress in the page.
    on_finish : callable
        Called once the run has ended (finished, failed or cancelled), before the next run can start.
    """

    def __init__(self, state, set_status, on_finish):
        self.state = state
        self.set_status = set_status
        self.on_finish = on_finish
        self.thread: threading.Thread | None = None
        self._run_flags: _Run | None = None
        self.objective_history: list[float] = []

    @property
    def running(self) -> bool:
        return self._run_flags is not None

    @property
    def stop_event(self) -> threading.Event:
        """The current run's stop flag (a set, unused event when nothing runs)."""
        run = self._run_flags
        if run is None:
            done = threading.Event()
            done.set()
            return done
        return run.stop

    def start(self, optimize, params, stage, every: int, to_design) -> None:
        """Run ``optimize(params, stage)``; ``to_design(p)`` turns the optimizer's parameters into a design."""
        run = self._run_flags = _Run()
        self.objective_history.clear()
        self.set_status("running", f"stage {stage.name}: compiling ...")
        self.thread = threading.Thread(target=self._run, args=(run, optimize, params, stage, max(1, int(every)),
                                                               to_design),
                                       name="ctubes-explorer-optimize", daemon=True)
        self.thread.start()

    def cancel(self) -> bool:
        """Stop the current run now (see the class); False if nothing runs."""
        run = self._run_flags
        if run is None:
            return False
        run.stop.set()
        with run.lock:
            if run.abandoned or self._run_flags is not run:
                return False
            run.abandoned = True
        self.state.commit_preview()
        self.set_status("stopped", f"stopped after {run.iterations} iterations" if run.iterations else
                        "stopped while compiling")
        self._finish(run)
        return True

    def stop(self, timeout: float = 10) -> None:
        """Cancel the current run and give its thread ``timeout`` seconds to end (the server's shutdown)."""
        thread = self.thread
        self.cancel()
        if thread is not None:
            thread.join(timeout=timeout)

    def _finish(self, run: _Run) -> None:
        if self._run_flags is run:
            self._run_flags = None
            self.on_finish()

    def _run(self, run: _Run, optimize, params, stage, every: int, to_design) -> None:
        history = self.objective_history

        def callback(iteration, p, info):
            objective = float(info.get("objective", np.nan)) if isinstance(info, dict) else np.nan
            with run.lock:
                if run.abandoned:
                    return True
                history.append(objective)
                run.iterations = int(iteration)
                if iteration % every == 0:
                    with contextlib.suppress(CTubeError):
                        self.state.preview(to_design(p))
                    self.set_status("running", f"iteration {iteration}: objective {objective:.6g}")
            return run.stop.is_set()

        try:
            if not _OPTIMIZE_SLOT.acquire(blocking=False):
                with run.lock:
                    if not run.abandoned:
                        self.set_status("running", f"stage {stage.name}: waiting for a stopped run's compilation "
                                                   f"to end ...")
                _OPTIMIZE_SLOT.acquire()
            try:
                with run.lock:
                    if run.abandoned:
                        return
                    self.set_status("running", f"stage {stage.name}: compiling ...")
                result = optimize(params, stage, callback=callback, progress=False)
            finally:
                _OPTIMIZE_SLOT.release()
            with run.lock:
                if run.abandoned:
                    return
                run.abandoned = True  # from here on this run is over: a late Stop has nothing to cancel
                self.state.preview(to_design(result.params))
                self.state.commit_preview()
                self.set_status(result.status, f"{result.status} after {result.iterations} iterations: "
                                f"objective {result.objective:.6g} ({result.time_s:.1f} s)")
        except Exception as exc:  # noqa: BLE001  (the server must survive a failing optimization)
            with run.lock:
                if run.abandoned and self._run_flags is not run:
                    return
                run.abandoned = True
                self.state.commit_preview()
                self.set_status("failed", f"{type(exc).__name__}: {exc}")
        finally:
            if self.thread is threading.current_thread():
                self.thread = None
            self._finish(run)


def start_warm_up(M: int, N: int, then=None, pause=None) -> threading.Thread:
    """Compile the construction kernel for neighbouring sizes on a daemon thread (see ``pipeline.warm_up``),
    then run ``then()`` there (the server's warm-up of the page's other per-shape work); ``pause()`` is called
    before each compilation."""
    thread = threading.Thread(target=_warm_up, args=(M, N, then, pause), name="ctubes-explorer-warm-up",
                              daemon=True)
    thread.start()
    return thread


def _warm_up(M: int, N: int, then=None, pause=None) -> None:
    from ctubes.explorer.pipeline import warm_up

    with contextlib.suppress(Exception):  # only a speed-up; a failure here must not reach the user
        warm_up(M, N, pause=pause)
        if then is not None:
            then()
