"""Where a sweep's designs run: a local process pool, or a ``dask.distributed`` cluster.

One task is one design: :func:`run_point` runs it with :func:`ctubes.runs.pipeline.run_design`
and returns its row. Both backends take the same tasks and yield ``(task id, outcome)`` as tasks
finish; neither schedules anything itself.

- :class:`LocalPool`: ``concurrent.futures.ProcessPoolExecutor`` on the *spawn* context (JAX does
  not survive ``fork``), one process per design at a time, one thread each (XLA, BLAS); every
  process shares the persistent compilation cache (:mod:`ctubes._jax`), so only the first design
  of a shape compiles. A worker that dies breaks a process pool; the pool is then made again and
  the designs that had not finished are submitted again.
- :class:`DaskBackend`: ``distributed.Client.submit``; the scheduler reschedules the tasks of a lost
  worker. Dask is imported only here, and only when used.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path

from ctubes.runs.outcome import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OPTIMIZATION

__all__ = ["COLUMNS", "METRICS", "WORKER_ENV", "DaskBackend", "InProcess", "LocalPool", "metrics_row", "row_ok",
           "run_point"]

# One thread per design: XLA's Eigen pool and BLAS would otherwise each start one thread per core in every process.
WORKER_ENV = {
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "JAX_PLATFORMS": "cpu",
}

# Columns a sweep row takes from a run's result.json, in order.
METRICS = ("objective", "closure_error", "defect_angle_deg", "max_quad_nonplanarity", "min_gluing_edge_length",
           "self_intersections", "strips", "segments", "sheets")
# The columns of a sweep row after the swept values. ``exit_code`` is what `ctubes run` of the design would exit
# with (0: usable, whatever the run's status says about its tolerances), so a row is good when it is 0.
COLUMNS = ("id", "status", "exit_code", "error", "iterations", "evaluations", "time_s", "compile_s", *METRICS,
           "material_use", "run")


def worker_env(base=None) -> dict:
    """The variables a worker needs: ``WORKER_ENV``, keeping the XLA flags of ``base`` (default ``os.environ``).

    >>> worker_env({"XLA_FLAGS": "--xla_dump_to=/tmp/x"})["XLA_FLAGS"].split()[0]
    '--xla_dump_to=/tmp/x'
    """
    base = dict(os.environ if base is None else base)
    env = dict(WORKER_ENV)
    given = base.get("XLA_FLAGS", "").split()
    names = {f.lstrip("-").split("=")[0] for f in given}
    extra = [f for f in WORKER_ENV["XLA_FLAGS"].split() if f.lstrip("-").split("=")[0] not in names]
    env["XLA_FLAGS"] = " ".join(given + extra)
    return env


def metrics_row(result: dict) -> dict:
    """The sweep columns of a run's ``result.json``: iterations, times, objective, closure, fabrication.

    >>> metrics_row({"objective": 1.0, "stages": [{"iterations": 3, "evaluations": 5, "compile_s": 0.5}],
    ...              "total_time_s": 2.0, "fabrication": {"material_use": [0.5, 0.25]}})["material_use"]
    0.375
    """
    stages = result.get("stages") or []
    row = {
        "iterations": sum(int(s.get("iterations", 0)) for s in stages),
        "evaluations": sum(int(s.get("evaluations", 0)) for s in stages),
        "compile_s": sum(float(s.get("compile_s", 0.0)) for s in stages),
        "time_s": result.get("total_time_s"),
    }
    row.update({k: result.get(k) for k in METRICS})
    use = (result.get("fabrication") or {}).get("material_use")
    row["material_use"] = float(sum(use) / len(use)) if use else None
    return row


@contextlib.contextmanager
def _sigint_raises():
    """Ctrl-C interrupts the design being run (its checkpoint is kept); between designs a worker ignores it."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_point(task: dict) -> dict:
    """Run one design of a sweep; never raises for a failure of the design itself.

    Parameters
    ----------
    task : dict
        ``id``, ``recipe`` (:func:`ctubes.runs.sweep_load.recipe`: the worker loads the design again),
        ``out`` (its run folder),
        ``resume``, ``fabrication`` (bool), ``render_size``.

    Returns
    -------
    dict
        ``id``, ``status`` (the run's status, or ``interrupted``, ``bad_input``, ``error`` for a crash),
        ``exit_code`` (that of `ctubes run`), ``error`` (the run's message when the exit code is not 0),
        the :func:`metrics_row` columns, ``host`` and ``pid``, and ``artifacts``: the bytes of
        ``result.json`` and ``render.png``, for a client that does not share the workers' disk.
    """
    from ctubes.errors import CTubeError
    from ctubes.runs.pipeline import run_design
    from ctubes.runs.runner import run_kind
    from ctubes.runs.sweep_load import load_recipe

    started = time.perf_counter()
    out = Path(task["out"])
    row = {"id": task["id"], "status": "error", "exit_code": EXIT_OPTIMIZATION, "error": "",
           "host": os.uname().nodename, "pid": os.getpid()}
    in_main = _is_main_thread()
    try:
        with _sigint_raises() if in_main else contextlib.nullcontext():
            design = load_recipe(task["recipe"])
            # a Design, or a tube network's run kind: what `ctubes run` runs for each
            run = run_kind if hasattr(design, "state_key") else run_design
            outcome = run(design, out, resume=task.get("resume", False), quiet=True,
                          render_size=tuple(task.get("render_size", (900, 700))),
                          fabrication=task.get("fabrication", True))
        row.update(status=outcome.status, exit_code=outcome.exit_code,
                   error=outcome.message if outcome.exit_code else "")
        row.update(metrics_row(outcome.result))
    except KeyboardInterrupt:
        row.update(status="interrupted", exit_code=EXIT_INTERRUPTED, error="interrupted")
    except CTubeError as exc:
        row.update(status="bad_input", exit_code=EXIT_BAD_INPUT, error=str(exc))
    except Exception as exc:  # noqa: BLE001  (one design's crash is its row; the sweep goes on)
        tail = "".join(traceback.format_exception(exc)[-3:]).strip()
        row.update(status="error", error=f"{type(exc).__name__}: {exc}\n{tail}")
    if row.get("time_s") is None:
        row["time_s"] = time.perf_counter() - started
    row["artifacts"] = {name: (out / name).read_bytes() for name in ("result.json", "render.png")
                        if (out / name).is_file()}
    return row


def _is_main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def _init_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _environment(env: dict):
    """``os.environ`` updated with ``env`` for the block: spawned workers inherit it at start."""
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class InProcess:
    """Run the designs one after the other in this process (``workers=0``): debugging, quick bisections."""

    name = "in-process"

    def run(self, tasks):
        for task in tasks:
            row = run_point(task)
            yield task, row
            if row["status"] == "interrupted":  # Ctrl-C reached the design: the sweep stops too
                raise KeyboardInterrupt

    def close(self, cancel: bool = False) -> None:
        pass


class LocalPool:
    """A spawn-context process pool of ``workers`` processes, one thread each.

    Parameters
    ----------
    workers : int
    max_attempts : int
        A design in flight when a worker died is submitted again at most this many times in all.
    """

    name = "local"

    def __init__(self, workers: int = 1, max_attempts: int = 3):
        if workers < 1:
            raise ValueError(f"workers: expected at least 1, got {workers}")
        self.workers = workers
        self.max_attempts = max_attempts
        self._pool = None
        self._env = worker_env()

    def _new_pool(self):
        with _environment(self._env):
            return ProcessPoolExecutor(self.workers, mp_context=get_context("spawn"), initializer=_init_worker)

    def run(self, tasks):
        """Yield ``(task, row)`` as tasks finish; every task is yielded once. The processes stay for the next call."""
        attempts = {t["id"]: 0 for t in tasks}
        todo = list(tasks)
        while todo:
            if self._pool is None:
                self._pool = self._new_pool()
            with _environment(self._env):  # the pool starts its processes on demand, at submit
                futures = {self._pool.submit(run_point, t): t for t in todo}
            for t in todo:
                attempts[t["id"]] += 1
            todo = []
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    task = futures[f]
                    try:
                        row = f.result()
                    except BrokenProcessPool:
                        if attempts[task["id"]] < self.max_attempts:
                            todo.append(task)
                            continue
                        row = _lost(task, f"its worker process died {attempts[task['id']]} times")
                    except Exception as exc:  # noqa: BLE001  (e.g. a row that does not unpickle: the design's row)
                        row = _lost(task, f"{type(exc).__name__}: {exc}")
                    yield task, row
            if todo:  # a worker died: every unfinished design of the broken pool goes to a new one
                self._pool.shutdown(wait=True)
                self._pool = None

    def close(self, cancel: bool = False) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=cancel)
            self._pool = None


def _lost(task, why: str) -> dict:
    return {"id": task["id"], "status": "error", "exit_code": EXIT_OPTIMIZATION, "error": f"design lost: {why}",
            "time_s": None, "artifacts": {}}


def row_ok(row: dict) -> bool:
    """True for a design whose run exited 0 (``ok``, or a usable state such as ``max_iterations``)."""
    return row.get("exit_code") == 0 or (row.get("exit_code") is None and row.get("status") == "ok")


class DaskBackend:
    """Run the tasks on a ``distributed.Client``: an existing one, a scheduler address or a new LocalCluster.

    Parameters
    ----------
    client : distributed.Client, optional
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running ``dask scheduler``.
    workers : int, optional
        Start a ``LocalCluster`` of this many one-thread worker processes (closed by :meth:`close`).
    """

    name = "dask"

    def __init__(self, client=None, scheduler: str | None = None, workers: int | None = None):
        from distributed import Client, LocalCluster

        self._own = []
        if client is None and scheduler:
            client = Client(scheduler)
            self._own.append(client)
        elif client is None:
            cluster = LocalCluster(n_workers=workers or 1, threads_per_worker=1, processes=True,
                                   dashboard_address=None, env=worker_env())
            client = Client(cluster)
            self._own += [client, cluster]
        self.client = client
        self._futures = []

    def run(self, tasks):
        """Yield ``(task, row)`` as tasks finish; a task whose worker died is run again by the scheduler."""
        from distributed import as_completed

        stamp = f"{os.getpid()}-{time.time_ns()}"
        futures = {self.client.submit(run_point, t, key=f"ctubes-sweep-{t['id']}-{stamp}", pure=False): t
                   for t in tasks}
        self._futures = list(futures)
        for f in as_completed(futures):
            task = futures[f]
            try:
                yield task, f.result()
            except Exception as exc:  # noqa: BLE001  (KilledWorker and the like: the design is a failed row)
                yield task, _lost(task, f"{type(exc).__name__}: {exc}")

    def close(self, cancel: bool = False) -> None:
        if cancel and self._futures:
            self.client.cancel(self._futures)
        for obj in self._own:
            obj.close()
        self._own = []
