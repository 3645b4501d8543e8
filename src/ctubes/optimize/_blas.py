"""Keep OpenBLAS single-threaded while the solver runs.

scipy's L-BFGS-B calls BLAS on tiny vectors between two XLA evaluations; a
multi-threaded OpenBLAS then fights XLA's threads for the cores and each
iteration costs milliseconds instead of microseconds (measured: 300 iterations
of Fig. 9 design (3) take 2.5 s instead of 0.56 s). No extra dependency: the
OpenBLAS libraries already loaded are found in ``/proc/self/maps`` and called
through ctypes; elsewhere this is a no-op.
"""

from __future__ import annotations

import contextlib
import ctypes
import sys

_PREFIXES = ("openblas", "scipy_openblas")
_SUFFIXES = ("", "64_", "_64_")


def _libraries():
    if not sys.platform.startswith("linux"):
        return []
    try:
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f if "openblas" in line.lower() and ".so" in line}
    except OSError:
        return []
    handles = []
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in _PREFIXES:
            for suffix in _SUFFIXES:
                get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                if get is not None and put is not None:
                    get.restype = ctypes.c_int
                    put.argtypes = [ctypes.c_int]
                    handles.append((get, put))
                    break
            else:
                continue
            break
    return handles


@contextlib.contextmanager
def single_threaded_blas():
    """Context in which every loaded OpenBLAS uses one thread; the previous counts are restored after."""
    saved = []
    try:
        for get, put in _libraries():
            try:
                saved.append((put, int(get())))
                put(1)
            except (OSError, ValueError):  # pragma: no cover - foreign ABI
                continue
    except Exception:  # noqa: BLE001  (never let a speed knob break a run)
        saved = []
    try:
        yield
    finally:
        for put, n in saved:
            with contextlib.suppress(Exception):
                put(n)
