"""A second process that writes the outputs drawn with matplotlib, fpdf2 and ezdxf while the run goes on.

Importing those three libraries costs a fresh ``ctubes run`` about 0.8 s of CPU (matplotlib builds its artists'
docstrings when it is imported) and writing the sheet files and ``history.png`` about 1 s more, all of it Python
that holds the GIL, so a thread cannot overlap it with the rest. A process can: the sidecar starts before the run
imports JAX, imports the libraries on the other core meanwhile, and writes the files it is sent
(:data:`WRITERS`) while the run's own process writes the renders, the assembly map and the rest. The bytes are
those the run's process would have written: the same functions run on the same data.

Only the ``ctubes run`` command starts one (:func:`prestart`), and only with a core to spare, in a process that has
not imported the libraries already (:func:`wanted`); a run from Python (``run_design``, a sweep's worker, the
explorer) writes in-process. ``CTUBES_SIDECAR=0`` turns the sidecar off, ``CTUBES_SIDECAR=1`` gives every run one.
If the sidecar cannot start or dies, its jobs are run in-process instead.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import signal
import subprocess
import sys
import threading
from pathlib import Path

__all__ = ["ENV", "Sidecar", "WRITERS", "prestart", "run_job", "take", "wanted"]

#: The environment variable that turns the sidecar off (``0``) or on (``1``) whatever :func:`wanted` would say.
ENV = "CTUBES_SIDECAR"
#: Job names and the functions that do them, ``(module, function)``; the sidecar imports every module at start.
WRITERS = {
    "svg": ("ctubes.fabrication.svg", "write_svg"),
    "dxf": ("ctubes.fabrication.dxf", "write_dxf"),
    "pdf": ("ctubes.fabrication.pdf", "write_pdf"),
    "png": ("ctubes.fabrication.pdf", "write_png"),
    "history": ("ctubes.runs.report", "write_history_plot"),
}
#: Imported by the sidecar before its first job (what the writers import on first use).
_PRELOAD = ("matplotlib.backends.backend_agg", "matplotlib.figure", "matplotlib.collections", "matplotlib.patches",
            "matplotlib.lines", "ctubes.fabrication.printing")
_HEAVY = ("matplotlib", "fpdf", "ezdxf")


def wanted() -> bool:
    """Whether a sidecar would pay off here: on unless ``CTUBES_SIDECAR=0``, a one-core machine, a machine so busy
    that no core would be free for it (load average over twice the cores; it costs 0.3 to 0.5 s of CPU more in
    all), or a process that has imported matplotlib, fpdf2 or ezdxf already (then they cost it nothing more).

    Measured on 2 cores busy with other work, warm default ``ctubes run``, medians: the outputs 2.6 -> 2.0 s at
    load 3.2-3.7, the whole process 4.8 -> 3.6 s once at load 3.0-3.6 and 5.2 -> 5.4 s once at load 3.2-3.7 (its
    imports then compete with the run's for the one core left); no difference at load 8-13."""
    setting = os.environ.get(ENV, "").strip()
    if setting in ("0", "1"):
        return setting == "1"
    cores = os.cpu_count() or 1
    with contextlib.suppress(OSError, AttributeError):  # no load average (Windows): assume a free core
        if os.getloadavg()[0] > 2 * cores:
            return False
    return cores > 1 and not any(name in sys.modules for name in _HEAVY)


_early: list = []  # the sidecar prestart() started, until a run takes it


def prestart() -> None:
    """Start a sidecar now if :func:`wanted`, for this process's next run to :func:`take`.

    ``ctubes run`` calls this before it imports JAX: the sidecar's imports then use the other core while this
    process imports JAX and the rest, which it does on one core.
    """
    if not _early and wanted():
        _early.append(Sidecar())


def take():
    """The sidecar :func:`prestart` started, else a new one if ``CTUBES_SIDECAR=1``, else None.

    A run from Python (``run_design``, a sweep's worker) has none unless asked: only ``ctubes run`` prestarts one.
    """
    if _early:
        return _early.pop()
    return Sidecar() if os.environ.get(ENV, "").strip() == "1" else None


def run_job(name: str, args: tuple, kwargs: dict) -> None:
    """Do one job of :data:`WRITERS` in this process."""
    import importlib

    module, function = WRITERS[name]
    getattr(importlib.import_module(module), function)(*args, **kwargs)


class Sidecar:
    """The second process: :meth:`submit` jobs as they come, then :meth:`wait` for what became of each.

    Jobs are ``(key, name, args, kwargs)``: ``key`` names the job in the answer, ``name`` is one of
    :data:`WRITERS`. The sidecar does each job as it arrives. Jobs that cannot be sent (they do not pickle) or a
    sidecar that is gone make the jobs run in-process at :meth:`wait`.
    """

    def __init__(self):
        self._proc: subprocess.Popen | None = None
        self._jobs: list = []
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        src = str(Path(__file__).resolve().parents[2])  # the folder ctubes is imported from
        code = f"import sys; sys.path.insert(0, {src!r}); from ctubes.runs.sidecar import _main; _main()"
        try:
            self._proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                          stdout=subprocess.PIPE, close_fds=True)
        except OSError:
            return
        # a thread feeds the pipe: the sidecar reads it only once it has imported its libraries
        self._sender = threading.Thread(target=self._send, args=(self._proc.stdin,), name="ctubes-sidecar-send",
                                        daemon=True)
        self._sender.start()

    def _send(self, stream) -> None:
        with contextlib.suppress(OSError, ValueError):  # a sidecar that died: wait() runs the jobs here
            while (data := self._queue.get()) is not None:
                stream.write(data)
                stream.flush()
        with contextlib.suppress(OSError, ValueError):
            stream.close()

    def submit(self, jobs) -> None:
        """Send ``jobs`` to the sidecar; returns at once."""
        jobs = list(jobs)
        self._jobs += jobs
        if self._proc is None:
            return
        try:
            for job in jobs:
                self._queue.put(pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL))
        except Exception:  # noqa: BLE001  (a job that does not pickle: every job is run in-process at wait)
            self.close()

    def wait(self) -> dict:
        """``{key: None or the exception it raised}`` for every job submitted, once all are done."""
        jobs, self._jobs = self._jobs, []
        answer, ran = None, self._proc is not None
        if ran:
            self._queue.put(None)
            try:
                out = self._proc.stdout.read()
                answer = pickle.loads(out) if self._proc.wait() == 0 and out else None
            except Exception:  # noqa: BLE001  (a truncated answer: the jobs are run here)
                answer = None
            finally:
                self.close()
        if not isinstance(answer, dict) or set(answer) != {key for key, *_ in jobs}:
            if ran:
                _remove_partial_files(jobs)
            answer = {key: _attempt(name, args, kwargs) for key, name, args, kwargs in jobs}
        return answer

    def close(self) -> None:
        """Stop the sidecar, whatever it is doing."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        self._queue.put(None)
        if proc.poll() is None:
            proc.kill()
        for stream in (proc.stdin, proc.stdout):
            with contextlib.suppress(OSError, ValueError):
                stream.close()
        with contextlib.suppress(OSError):
            proc.wait()

    def __del__(self):  # a run that failed before wait(): no process left behind
        with contextlib.suppress(Exception):
            self.close()


def _remove_partial_files(jobs) -> None:
    """The temporary files a sidecar that died left beside the files of ``jobs`` (``ctubes.io.atomic`` names)."""
    for _, _, args, _ in jobs:
        if args and isinstance(args[0], Path):
            for tmp in args[0].parent.glob(f".{args[0].name}.*.tmp"):
                with contextlib.suppress(OSError):
                    tmp.unlink()


def _attempt(name: str, args: tuple, kwargs: dict):
    """None if the job ran, else the exception it raised (sent back to the run's process)."""
    try:
        run_job(name, args, kwargs)
    except Exception as exc:  # noqa: BLE001
        return exc
    return None


def _portable(exc: BaseException | None):
    """``exc`` if it pickles, else a RuntimeError saying the same."""
    if exc is None:
        return None
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def _main() -> None:
    """The sidecar: import the writers, read the jobs from stdin, do them, answer on stdout."""
    import importlib

    # Ctrl-C is the run's to handle: it closes the pipes and kills this process.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # the answer goes to the real stdout; anything a library prints goes to stderr
    answer_stream = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    for module in dict.fromkeys([m for m, _ in WRITERS.values()] + list(_PRELOAD)):
        with contextlib.suppress(ImportError):
            importlib.import_module(module)
    answer = {}
    stream = sys.stdin.buffer
    while True:
        try:
            key, name, args, kwargs = pickle.load(stream)
        except EOFError:
            break
        answer[key] = _portable(_attempt(name, args, kwargs))
    with contextlib.suppress(BrokenPipeError):  # the run's process is gone: nobody to answer
        answer_stream.write(pickle.dumps(answer, protocol=pickle.HIGHEST_PROTOCOL))
        answer_stream.close()
