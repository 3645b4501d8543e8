"""The compiled objective kept across processes: traced, lowered and compiled once, then read back from disk.

The persistent compilation cache (:mod:`ctubes._jax`) saves XLA's part, but every process would still
trace and lower the objective (0.2-1 s for a gallery design), and even one that reads the lowered program
back (``jax.export``) lowers the call to it again and hashes it to find XLA's entry. :func:`load_or_export`
keeps in ``<cache>/exported/``:

- ``<structure>.jaxexport``: the lowered program (StableHLO), and ``<structure>.ref``, the name of its
  executable. ``<structure>`` hashes the problem's structure key, the jax and jaxlib versions and the
  source of the modules the objective is made of, so an edited term or a new jax never reads a stale file.
- ``<program>.xla``: the compiled executable (``jax.experimental.serialize_executable``), named by a hash
  of the lowered program, the versions, the CPU and ``XLA_FLAGS``; an edit that leaves the program as it
  was finds it again after one trace.

The warm path reads the ``.ref`` and loads the executable: no tracing, no lowering, no cache key (Fig. 9
(1): 0.10 -> 0.07 s of CPU to the first value, most of it XLA reading the executable). The files are
code read back from the user's own cache folder, as the persistent cache's entries are.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import platform
import re
import tempfile
from pathlib import Path

import jax
import jaxlib
import numpy as np
from jax import export

from ctubes._jax import cache_dir

__all__ = ["exported_dir", "load_or_export"]

_LOC = re.compile(r"\s*loc\([^()]*\)")


def exported_dir() -> Path | None:
    """Folder of the exported objectives, or None when the cache is off."""
    base = cache_dir()
    return None if base is None else base / "exported"


@functools.cache
def _source_digest() -> str:
    """Hash of the source the compiled objective is built from (the package's core and optimize layers)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted([*root.glob("*.py"), *(root / "core").glob("*.py"), *(root / "optimize").glob("*.py")]):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


@functools.cache
def _machine() -> str:
    """What a compiled executable depends on besides jax: the CPU it was compiled for and XLA's flags."""
    flags = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            flags = next((line for line in f if line.startswith("flags")), "")
    except OSError:
        pass
    return repr((platform.machine(), flags, os.environ.get("XLA_FLAGS", "")))


def _file_name(key: tuple) -> str:
    text = repr((key, jax.__version__, jaxlib.__version__, jax.config.jax_enable_x64, _source_digest()))
    return hashlib.sha256(text.encode()).hexdigest()[:40] + ".jaxexport"


def _write(path: Path, data: bytes) -> None:
    """Atomic write (another process may read the same file); a failure only costs the next run a trace."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError:
        pass


def _signature(args) -> tuple:
    """Tree structure, shapes and dtypes of ``args``: what a compiled executable accepts."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    return tree, tuple((tuple(np.shape(v)), np.dtype(v.dtype).name if hasattr(v, "dtype") else np.result_type(v).name)
                       for v in leaves)


def _load_executable(path: Path, args):
    """The executable saved at ``path`` if it reads back and accepts ``args``, else None."""
    from jax.experimental import serialize_executable

    try:
        payload, in_tree, out_tree = pickle.loads(path.read_bytes())
        compiled = serialize_executable.deserialize_and_load(payload, in_tree, out_tree)
    except Exception:  # noqa: BLE001  (missing, truncated, or from another jaxlib build: compile again)
        return None
    info = compiled.args_info[0]  # (args, kwargs) -> args
    expected = _signature(jax.tree_util.tree_map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype), info))
    if expected != _signature(args):
        return None
    try:
        jax.block_until_ready(compiled(*args))  # an executable missing a kernel fails only when it runs
    except Exception:  # noqa: BLE001
        return None
    return compiled


def _save_executable(path: Path, compiled, args) -> bool | None:
    """Save ``compiled``: True if it reads back and runs, False if not (one read from the persistent cache
    lacks its kernels' object code when serialized again), None if it cannot be serialized at all."""
    from jax.experimental import serialize_executable

    try:
        data = pickle.dumps(serialize_executable.serialize(compiled), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # noqa: BLE001  (a backend or program that cannot be serialized: the .jaxexport still helps)
        return None
    _write(path, data)
    if path.is_file() and _load_executable(path, args) is not None:
        return True
    path.unlink(missing_ok=True)
    return False


def _executable_name(exp) -> str:
    """The executable's file: named by the lowered program itself, so that an edit of the source that leaves
    the program as it was (most edits) finds the executable compiled before.

    The program's source locations (file, line and the caller's stack) are left out of the hash.
    """
    text = "\n".join(_LOC.sub("", line) for line in exp.mlir_module().splitlines() if not line.startswith("#loc"))
    h = hashlib.sha256(text.encode())
    h.update(repr((exp.in_tree, exp.in_avals, exp.out_tree, exp.out_avals, jax.__version__, jaxlib.__version__,
                   _machine())).encode())
    return h.hexdigest()[:40] + ".xla"


def _exported(path: Path, fn, args):
    """The lowered program: read from ``path``, or exported (and saved) now; None if jax cannot serialize."""
    if path.is_file():
        try:
            return export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # noqa: BLE001  (a truncated or foreign file, or no flatbuffers: export again)
            pass
    exp = export.export(jax.jit(fn))(*args)
    try:
        data = exp.serialize()
    except ImportError:  # jax serializes with flatbuffers, an optional dependency of jax
        return None
    _write(path, data)
    return exp


def load_or_export(key: tuple, fn, *args):
    """A callable computing ``fn(*args)`` for arguments shaped like ``args``, from the cache or compiled now.

    ``key`` must fix everything ``fn`` depends on besides its arguments (``Problem.structure_key``). The
    result is a compiled executable (``jax.stages.Compiled``) when the cache is on: it accepts exactly the
    tree structure, shapes and dtypes of ``args``. Without the cache, or if jax cannot serialize, plain
    ``jax.jit(fn)``.
    """
    folder = exported_dir()
    if folder is None:
        return jax.jit(fn)
    name = _file_name(key)
    ref = folder / (name[:-len(".jaxexport")] + ".ref")  # the name of the executable of this structure
    if ref.is_file():
        compiled = _load_executable(folder / ref.read_text().strip(), args)
        if compiled is not None:
            return compiled
    exp = _exported(folder / name, fn, args)
    if exp is None:
        return jax.jit(fn)
    path = folder / _executable_name(exp)
    compiled = _load_executable(path, args) if path.is_file() else None
    if compiled is None:
        lowered = jax.jit(exp.call).lower(*args)
        compiled = lowered.compile()
        if _save_executable(path, compiled, args) is False:
            # read from the persistent cache: compile afresh, under a key of its own (the option, a timeout
            # of collectives, which these single-device programs have none of, changes nothing else)
            salt = 1_000_000 + int.from_bytes(os.urandom(3), "little")
            compiled = lowered.compile(compiler_options={"xla_cpu_collective_timeout_seconds": salt})
            _save_executable(path, compiled, args)
    if path.is_file():
        _write(ref, path.name.encode())
    return compiled
