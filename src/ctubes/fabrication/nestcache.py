"""Nestings kept across runs: a second run of the same design reads its sheets instead of nesting again.

sparrow spends seconds on a sheet, and a design run twice gives the same parts. :func:`cached` stores
each nesting in ``<cache>/nesting/`` (``<cache>`` as for the compilation cache, :func:`ctubes._jax.cache_dir`;
``CTUBES_CACHE_DIR=off`` turns this off too), in a file named by a hash of everything the placements depend
on: the outlines (rounded to :data:`DECIMALS` decimals, so that round-off between two runs of one design
still hits), the sheet, the gap, the rotation rule and its angles, the engine, its time limit and seed,
the sparrow adapter in effect (none without spyrrow; the tests put the raster packer in its place) and
spyrrow's version, and the source of the fabrication package, so that a changed packer never reads a stale
layout.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["cached", "folder", "nesting_key"]

#: Outlines are rounded to this many decimals (of the drawing unit, mm by default) before hashing. A
#: layout read for an outline that moved by less than that is still valid: sparrow keeps a sliver of
#: room around every part and the raster packer a whole grid cell.
DECIMALS = 6


def folder() -> Path | None:
    """Where nestings are kept, or None when the cache is off."""
    from ctubes._jax import cache_dir  # importing it starts JAX, which a fabrication run has already done

    base = cache_dir()
    return None if base is None else base / "nesting"


@functools.cache
def _source_digest() -> str:
    """Hash of the whole fabrication package's source.

    A list of "the nesting modules" went stale once already: the raster packer (pack.py) finishes sparrow's last
    sheet, and a run read a layout nested by the code of an hour before (same outlines, other bytes than a fresh
    solve). Any change to the package costs one more solve per design; a stale layout costs reproducibility.
    """
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(here.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _spyrrow_version() -> str:
    try:
        from importlib.metadata import version

        return version("spyrrow")
    except Exception:  # noqa: BLE001  (not installed, or installed without metadata)
        return "?"


def nesting_key(outlines, *args, solver: str | None) -> str:
    """Hash naming one nesting problem: ``outlines`` (rounded) and every other input in ``args``.

    ``args`` are plain numbers, strings, None or sequences of those; ``solver`` names the sparrow
    adapter in effect, None without spyrrow (then every engine is the raster packer).
    """
    h = hashlib.sha256()
    for P in outlines:
        # + 0.0 turns a rounded -0.0 into 0.0: both must hash alike
        A = np.ascontiguousarray(np.round(np.asarray(P, dtype=float), DECIMALS) + 0.0)
        h.update(repr(A.shape).encode())
        h.update(A.tobytes())
    rest = [None if a is None else [None if x is None else round(float(x), 12) for x in a]
            if isinstance(a, (list, tuple)) else a for a in args]
    h.update(repr((rest, solver, None if solver is None else _spyrrow_version(), _source_digest())).encode())
    return h.hexdigest()[:40]


def _read(path: Path, count: int):
    """The placements stored in ``path``, or None if missing, damaged or for another number of parts."""
    try:
        rows = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(rows, list) or len(rows) != count:
        return None
    try:
        return [(int(s), float(a), (float(x), float(y))) for s, a, x, y in rows]
    except (TypeError, ValueError):
        return None


def _write(path: Path, rows) -> None:
    """Atomic write (another run may read the same file); a failure only costs the next run a nesting."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
        with os.fdopen(fd, "w") as f:
            json.dump([[s, a, x, y] for s, a, (x, y) in rows], f)
        os.replace(tmp, path)
    except OSError:
        pass


def cached(key: str, count: int, compute, where: Path | None = None):
    """``compute()`` (a list of ``(sheet, angle, (ox, oy))``, one per part), read from the cache when stored.

    Parameters
    ----------
    key : str
        :func:`nesting_key` of the problem.
    count : int
        Number of parts: a stored file with another count is ignored.
    compute : callable
        Computes the placements on a miss; they are stored then.
    where : Path, optional
        The cache folder; default :func:`folder` (nothing is stored when that is None).

    Examples
    --------
    >>> import tempfile
    >>> where, calls = Path(tempfile.mkdtemp()), []
    >>> nest_once = lambda: calls.append(1) or [(0, 0.5, (1.0, 2.0))]
    >>> cached("k", 1, nest_once, where), cached("k", 1, nest_once, where), len(calls)
    ([(0, 0.5, (1.0, 2.0))], [(0, 0.5, (1.0, 2.0))], 1)
    """
    where = folder() if where is None else where
    path = None if where is None else where / f"{key}.json"
    if path is not None and path.is_file():
        rows = _read(path, count)
        if rows is not None:
            return rows
    rows = [(int(s), float(a), (float(o[0]), float(o[1]))) for s, a, o in compute()]
    if path is not None:
        _write(path, rows)
    return rows
