"""JAX set-up shared by every module: CPU, float64 and a persistent compilation cache.

Importing :mod:`ctubes` imports this module first, so that every array the
package creates is float64 and every jitted function is cached on disk: a
second process reuses the compiled code instead of compiling again.

The cache lives in ``$CTUBES_CACHE_DIR`` if set, else in
``$XDG_CACHE_HOME/ctubes/jax`` (``~/.cache/ctubes/jax``). Setting
``CTUBES_CACHE_DIR=off`` disables it.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)


def cache_dir() -> Path | None:
    """Directory of the persistent compilation cache, or None when disabled."""
    env = os.environ.get("CTUBES_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in {"", "0", "off", "none"} else Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ctubes" / "jax"


def _enable_cache() -> None:
    path = cache_dir()
    if path is None:
        return
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # a read-only home must not stop the library from working
    jax.config.update("jax_compilation_cache_dir", str(path))
    # Tiny eager ops recompile faster than a cache read; the kernels worth caching take longer.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


_enable_cache()
