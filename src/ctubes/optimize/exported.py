"""The compiled objective kept across processes: traced and lowered once, then read back from disk.

The persistent compilation cache (:mod:`ctubes._jax`) saves XLA's part, but every process would still
trace and lower the objective (0.2-1 s for a gallery design). :func:`load_or_export` keeps the lowered
program (``jax.export``, StableHLO) in ``<cache>/exported/``, named by a hash of the problem's structure
key, the jax and jaxlib versions and the source of the modules the objective is made of, so an edited
term or a new jax never reads a stale program. The warm path then only deserializes and loads XLA's
executable from the persistent cache.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
from pathlib import Path

import jax
import jaxlib
from jax import export

from ctubes._jax import cache_dir

__all__ = ["exported_dir", "load_or_export"]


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


def load_or_export(key: tuple, fn, *args):
    """A jitted callable computing ``fn(*args)``, read from the export cache or exported (and saved) now.

    ``key`` must fix everything ``fn`` depends on besides its arguments (``Problem.structure_key``).
    Without the cache, or if jax cannot serialize, plain ``jax.jit(fn)``.
    """
    folder = exported_dir()
    if folder is None:
        return jax.jit(fn)
    path = folder / _file_name(key)
    if path.is_file():
        try:
            return jax.jit(export.deserialize(bytearray(path.read_bytes())).call)
        except Exception:  # noqa: BLE001  (a truncated or foreign file, or no flatbuffers: export again)
            pass
    exp = export.export(jax.jit(fn))(*args)
    try:
        data = exp.serialize()
    except ImportError:  # jax serializes with flatbuffers, an optional dependency of jax
        return jax.jit(fn)
    _write(path, data)
    return jax.jit(exp.call)
