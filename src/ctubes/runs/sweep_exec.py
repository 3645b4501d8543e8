"""Where a sweep's designs run: a local process pool, or a ``dask.distributed`` cluster.

One task is one design: :func:`run_point` runs it with :func:`ctubes.runs.pipeline.run_design`
and returns its row. Both backends take the same tasks and yield ``(task id, outcome)`` as tasks
finish.

- :class:`LocalPool`: one single-process ``concurrent.futures.ProcessPoolExecutor`` per worker, on
  the *spawn* context (JAX does not survive ``fork``), one design per process at a time, one thread
  each (XLA, BLAS); every process shares the persistent compilation cache (:mod:`ctubes._jax`).
  Which free worker runs which design is :func:`pick_task`: a shape (:func:`shape_of`) the worker
  has run before, then the first design of a shape no one has started, then a shape another worker
  has finished; never a second design of a shape whose first is still compiling. A worker that dies
  is made again and its design submitted again; the other workers go on.
- :class:`DaskBackend`: ``distributed.Client.submit``; the first design of each shape is submitted
  first (and at a higher priority), the others of that shape once it has finished. The scheduler
  places them and reschedules the tasks of a lost worker. Dask is imported only here, and only when
  used.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path

from ctubes.runs.outcome import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OPTIMIZATION

__all__ = ["COLUMNS", "METRICS", "WORKER_ENV", "DaskBackend", "InProcess", "LocalPool", "metrics_row", "pick_task",
           "row_ok", "run_point", "shape_of"]

# One thread per design: XLA's Eigen pool and BLAS would otherwise each start one thread per core in every process.
# (XLA reads only ``--flags``: a bare ``intra_op_parallelism_threads=1``, as this once had, is ignored.) XLA's
# compiler still runs part of a compilation on other threads, whatever --xla_cpu_parallel_codegen_split_count says
# (a cold trefoil lamp: 2.6-2.9 s of CPU in 1.7-1.9 s of wall time on a free machine); see _worker_core.
WORKER_ENV = {
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "JAX_PLATFORMS": "cpu",
    "CTUBES_SIDECAR": "0",  # no second writer process per design (ctubes.runs.sidecar), even if the user asks for one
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
        the :func:`metrics_row` columns, ``host``, ``pid``, ``cpu_s`` (the worker process's CPU seconds for
        this design, all threads: on a busy machine a truer cost than ``time_s``), and ``artifacts``: the bytes of
        ``result.json`` and ``render.png``, for a client that does not share the workers' disk.
    """
    from ctubes.errors import CTubeError
    from ctubes.runs.pipeline import run_design
    from ctubes.runs.runner import run_kind
    from ctubes.runs.sweep_load import load_recipe

    started, cpu_started = time.perf_counter(), time.process_time()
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
    row["cpu_s"] = time.process_time() - cpu_started
    row["artifacts"] = {name: (out / name).read_bytes() for name in ("result.json", "render.png")
                        if (out / name).is_file()}
    return row


def _warm_up() -> None:
    """A worker's one-time start (the run pipeline's imports, JAX's CPU backend) while the sweep loads its designs."""
    import jax

    import ctubes.runs.pipeline  # noqa: F401

    jax.devices()


def _is_main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def _init_worker(core=None) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if core is not None:
        with contextlib.suppress(AttributeError, OSError):  # no sched_setaffinity (macOS, Windows): not pinned
            os.sched_setaffinity(0, {core})


def _worker_core(w: int, workers: int):
    """The core worker ``w`` is pinned to when the workers fill the cores, else None (free to use any).

    XLA compiles partly on other threads: with a core to spare that makes a compilation faster, but with as many
    workers as cores the threads only fight the other workers (pinned, the same cold design takes 2.5 s of CPU in
    2.5 s of wall time, unpinned 2.6-2.9 s of CPU).
    """
    try:
        cores = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None
    return cores[w % len(cores)] if workers >= len(cores) > 1 else None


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

    def start(self, n: int) -> None:
        pass

    def run(self, tasks):
        for task in tasks:
            row = run_point(task)
            yield task, row
            if row["status"] == "interrupted":  # Ctrl-C reached the design: the sweep stops too
                raise KeyboardInterrupt

    def close(self, cancel: bool = False) -> None:
        pass


def shape_of(task: dict) -> str:
    """What decides a design's compiled programs, as far as the sweep can tell without building them.

    The swept values that are not floats (``K``, ``M``, ``sides``, a term's name...) change array shapes
    or the program; a float (a radius, a weight) changes only the numbers fed to it. Designs of one shape
    share the first one's compilation; the guess only orders the work, it never changes a result.

    >>> shape_of({"point": {"generatrix.circumradius": 0.2, "generatrix.sides": 4}})
    '{"generatrix.sides": 4}'
    """
    point = task.get("point") or {}
    return json.dumps({k: v for k, v in point.items() if not isinstance(v, float)}, sort_keys=True, default=str)


def pick_task(queue: list, mine: set, finished: set, compiling: set) -> int | None:
    """Index in ``queue`` of the task a free worker runs next, or None to wait.

    Parameters
    ----------
    queue : list of dict
        The tasks not started, in point order.
    mine : set of str
        The shapes (:func:`shape_of`) this worker process has run: their programs are in its memory.
    finished : set of str
        The shapes of which some design has finished: their programs are in the persistent cache.
    compiling : set of str
        The shapes of the designs running now on other workers.

    Returns
    -------
    int or None
        The first design of a shape nobody has started (the long compilations go first, side by side, and the
        short designs after them fill in the end), then a shape of ``mine`` (nothing to compile), then a shape
        finished elsewhere (read from the disk cache). None when every task left is of a shape whose first
        design is still running elsewhere: starting one would compile the same programs twice at once.

    >>> q = [{"point": {"K": 12}}, {"point": {"K": 18}}, {"point": {"K": 12}}]
    >>> pick_task(q, mine=set(), finished=set(), compiling={shape_of(q[0])})
    1
    >>> pick_task(q[2:], mine=set(), finished=set(), compiling={shape_of(q[0])}) is None
    True
    """
    shapes = [shape_of(t) for t in queue]
    for rule in (lambda s: s not in mine and s not in finished and s not in compiling, lambda s: s in mine,
                 lambda s: s in finished):
        k = next((i for i, s in enumerate(shapes) if rule(s)), None)
        if k is not None:
            return k
    return None


class LocalPool:
    """``workers`` spawn-context worker processes, one thread each, one design each at a time.

    Each worker is a one-process ``ProcessPoolExecutor`` so that the sweep chooses which worker runs which
    design (:func:`pick_task`): a design of a shape a worker has already run costs it no compilation at all,
    where another process would still load the programs from the disk cache and trace the eager operations
    of that shape again.

    Parameters
    ----------
    workers : int
    max_attempts : int
        A design in flight when its worker died is submitted again at most this many times in all.
    """

    name = "local"

    def __init__(self, workers: int = 1, max_attempts: int = 3):
        if workers < 1:
            raise ValueError(f"workers: expected at least 1, got {workers}")
        self.workers = workers
        self.max_attempts = max_attempts
        self._pools = [None] * workers
        self._shapes = [set() for _ in range(workers)]  # the shapes each live worker process has run
        self._finished: set = set()
        self._env = worker_env()

    def _pool(self, w: int) -> ProcessPoolExecutor:
        if self._pools[w] is None:
            with _environment(self._env):
                self._pools[w] = ProcessPoolExecutor(1, mp_context=get_context("spawn"), initializer=_init_worker,
                                                     initargs=(_worker_core(w, self.workers),))
            self._shapes[w] = set()
        return self._pools[w]

    def _submit(self, w: int, task: dict, fn=run_point):
        with _environment(self._env):  # the executor starts its process on demand, at submit
            return self._pool(w).submit(fn, task)

    def start(self, n: int) -> None:
        """Start the processes ``n`` designs will use (at most ``workers``) now: they import while the designs load."""
        for w in range(min(n, self.workers)):
            if self._pools[w] is None:
                self._submit(w, None, fn=_warm_up_task)

    def _start(self, queue: list, running: dict, attempts: dict) -> None:
        """Give every free worker the task :func:`pick_task` chooses for it."""
        for w in range(self.workers):
            if not queue or any(rw == w for rw, _ in running.values()):
                continue
            k = pick_task(queue, self._shapes[w], self._finished, {shape_of(t) for _, t in running.values()})
            if k is None:
                continue
            task = queue.pop(k)
            try:
                future = self._submit(w, task)
            except BrokenProcessPool:  # its process died between two designs
                self._pools[w] = None
                future = self._submit(w, task)
            attempts[task["id"]] += 1
            running[future] = (w, task)
            self._shapes[w].add(shape_of(task))

    def run(self, tasks):
        """Yield ``(task, row)`` as tasks finish; every task is yielded once. The processes stay for the next call."""
        attempts = {t["id"]: 0 for t in tasks}
        queue, running = list(tasks), {}
        while queue or running:
            self._start(queue, running, attempts)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for f in done:
                w, task = running.pop(f)
                try:
                    row = f.result()
                except BrokenProcessPool:  # its process died: a new one for this worker, the design again
                    self._pools[w].shutdown(wait=True)
                    self._pools[w] = None
                    if attempts[task["id"]] < self.max_attempts:
                        queue.insert(0, task)
                        continue
                    row = _lost(task, f"its worker process died {attempts[task['id']]} times")
                except Exception as exc:  # noqa: BLE001  (e.g. a row that does not unpickle: the design's row)
                    row = _lost(task, f"{type(exc).__name__}: {exc}")
                self._finished.add(shape_of(task))
                yield task, row

    def close(self, cancel: bool = False) -> None:
        for w, pool in enumerate(self._pools):
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=cancel)
                self._pools[w] = None


def _warm_up_task(_) -> None:
    _warm_up()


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

    def start(self, n: int) -> None:
        """Nothing: a Dask worker runs only what the scheduler gives it."""

    def run(self, tasks):
        """Yield ``(task, row)`` as tasks finish; a task whose worker died is run again by the scheduler.

        The first design of each shape (:func:`shape_of`) goes first, at priority 1; the others of a shape are
        submitted when its first has finished, so that two workers never compile the same programs at once, and
        preferably to the worker that ran it (a loose restriction: its programs are in that process's memory; an
        idle worker may still steal them, and a lost worker's designs go elsewhere).
        """
        from distributed import as_completed

        stamp = f"{os.getpid()}-{time.time_ns()}"
        futures, waiting = {}, {}
        for t in tasks:
            waiting.setdefault(shape_of(t), []).append(t)

        def submit(t, priority, where=None):
            f = self.client.submit(run_point, t, key=f"ctubes-sweep-{t['id']}-{stamp}", pure=False, priority=priority,
                                   workers=where or None, allow_other_workers=bool(where))
            futures[f] = t
            self._futures.append(f)
            return f

        self._futures = []
        pending = as_completed([submit(ts[0], 1) for ts in waiting.values()])
        for f in pending:
            task = futures[f]
            later = waiting.pop(shape_of(task), [None])[1:]
            where = self._where(f) if later else None
            for t in later:
                pending.add(submit(t, 0, where))
            try:
                yield task, f.result()
            except Exception as exc:  # noqa: BLE001  (KilledWorker and the like: the design is a failed row)
                yield task, _lost(task, f"{type(exc).__name__}: {exc}")

    def _where(self, future) -> list:
        """The worker that holds ``future``'s result, i.e. that ran it (empty if it is gone)."""
        try:
            return sorted(self.client.who_has([future]).get(future.key, ()))
        except Exception:  # noqa: BLE001  (a lost worker or scheduler: no preference)
            return []

    def close(self, cancel: bool = False) -> None:
        if cancel and self._futures:
            self.client.cancel(self._futures)
        for obj in self._own:
            obj.close()
        self._own = []
