"""The run folder: where it is, who writes into it, and how a run's files land in it.

- :func:`default_out_dir`: ``--out``, or ``./ctubes-out/<design name>`` when the name is one plain folder name
  (a name never chooses a path outside ``ctubes-out/``).
- :func:`folder_lock`: one run at a time per folder. The lock file ``.ctubes.lock`` holds the owner's pid; the
  operating system drops the lock when that process ends, however it ends (``kill -9`` too).
- :class:`Staging`: a run's outputs are written into ``.ctubes-staging/`` and moved into place only once all of
  them are written. A full disk or a read-only file on the way loses nothing of the previous run, and a kill
  never leaves the folder half old, half new: a complete staging folder is finished by the next run
  (:func:`recover`), an incomplete one is dropped. The files of an earlier run that this one did not write are
  removed (the list of the last run's files is ``.ctubes-files``), so no stale part is ever cut.
- :class:`RunFolderError`: the environment, not the input (exit code :data:`EXIT_ENVIRONMENT`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import socket
from pathlib import Path

from ctubes.design.statuses import EXIT_ENVIRONMENT
from ctubes.errors import DesignError
from ctubes.io.atomic import atomic_write_text

try:
    import fcntl
except ImportError:  # pragma: no cover  (Windows: the pid check alone)
    fcntl = None

__all__ = ["EXIT_ENVIRONMENT", "LOCK_NAME", "MANIFEST_NAME", "STAGING_NAME", "RunFolderError", "Staging",
           "default_out_dir", "environment_error", "finished_run", "folder_lock", "prepare_folder", "recover",
           "run_folder", "safe_folder_name", "write_staged"]

# EXIT_ENVIRONMENT (74, ``EX_IOERR`` of sysexits.h): the folder is read-only, a file, on a full disk, or in use by
# another run; documented with the statuses (ctubes.design.statuses)
LOCK_NAME = ".ctubes.lock"
STAGING_NAME = ".ctubes-staging"
MANIFEST_NAME = ".ctubes-files"
_COMPLETE = ".complete"
#: Files of the run folder that are not outputs: never staged, never removed as stale.
_KEPT = {LOCK_NAME, STAGING_NAME, MANIFEST_NAME, "progress.json", "checkpoint"}


class RunFolderError(Exception):
    """The run folder cannot be written: not bad input, but the machine (exit code :data:`EXIT_ENVIRONMENT`).

    Attributes
    ----------
    path : Path
        The file or folder that could not be used.
    reason : str
    """

    def __init__(self, path, reason: str):
        self.path, self.reason = Path(path), reason
        super().__init__(f"{path}: {reason}")


def safe_folder_name(name: str) -> bool:
    """Whether ``name`` is one folder name that stays inside its parent.

    >>> [safe_folder_name(n) for n in ("trefoil-lamp", "../x", "/tmp/x", "a/b", "..", "", "a\\x00b")]
    [True, False, False, False, False, False, False]
    """
    return (bool(name) and name not in (".", "..") and not any(c in name for c in "/\\\x00")
            and not Path(name).is_absolute() and ":" not in name[:2])


def default_out_dir(kind, out=None) -> Path:
    """``out`` if given, else ``./ctubes-out/<design name>``; a name that would leave ``ctubes-out/`` is refused.

    Raises
    ------
    DesignError
        ``design.name`` is not one plain folder name (``..``, a path, an absolute path, a NUL byte).
    """
    if out is not None:
        return Path(out)
    if not safe_folder_name(str(kind.name)):
        raise DesignError(str(kind.source), [("design.name", f"{str(kind.name)!r} cannot name a folder in "
                                              "ctubes-out/: expected one folder name without '/', '\\', '..' or "
                                              "NUL (or give --out)")])
    return Path("ctubes-out") / kind.name


def environment_error(exc: OSError, out_dir: Path) -> RunFolderError:
    """A :class:`RunFolderError` naming the file ``exc`` is about (or the folder) and what is wrong."""
    path = Path(exc.filename) if exc.filename else Path(out_dir)
    if path.name.startswith(".") and path.name.endswith(".tmp"):  # atomic_write's temporary: name the target
        path = path.with_name(path.name[1:].rsplit(".", 2)[0])
    if STAGING_NAME in path.parts:  # the staged copy of an output: name the output
        path = Path(*[part for part in path.parts if part != STAGING_NAME])
    reasons = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is exhausted",
               errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied (read-only?)",
               errno.EPERM: "permission denied", errno.ENOTDIR: "a part of the path is a file, not a folder",
               errno.EEXIST: "exists and is not a folder"}
    reason = reasons.get(exc.errno, exc.strerror or str(exc))
    return RunFolderError(path, f"cannot write: {reason}; the files of an earlier run in {out_dir} are kept")


def prepare_folder(out_dir: Path) -> None:
    """Create ``out_dir`` (and its parents) or raise :class:`RunFolderError` saying why it cannot be."""
    if out_dir.exists() and not out_dir.is_dir():
        raise RunFolderError(out_dir, "is a file, not a folder: give another --out")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise environment_error(exc, out_dir) from None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _owner(path: Path) -> int | None:
    try:
        first = path.read_text().split()
        return int(first[0]) if first else None
    except (OSError, ValueError):
        return None


@contextlib.contextmanager
def folder_lock(out_dir: Path):
    """Hold ``out_dir/.ctubes.lock`` for the block; a folder another live run holds raises :class:`RunFolderError`.

    The file says who holds it (``pid host``); the lock itself is the operating system's (``flock``), which
    ends with its process, so the lock of a killed run is broken by the next one. The file stays (empty).
    """
    path = out_dir / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise environment_error(exc, out_dir) from None
    try:
        _acquire(fd, path, out_dir)
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
            os.fsync(fd)  # a full disk shows here, before any work
        except OSError as exc:
            raise environment_error(exc if exc.filename else OSError(exc.errno, exc.strerror, str(path)),
                                    out_dir) from None
        try:
            yield path
        finally:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # releases the flock


def _acquire(fd: int, path: Path, out_dir: Path) -> None:
    busy = f"in use by another ctubes run (pid {{}}, lock file {path}): wait for it to end or give another --out"
    if fcntl is None:
        owner = _owner(path)
        if owner is not None and owner != os.getpid() and _alive(owner):
            raise RunFolderError(out_dir, busy.format(owner))
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        raise RunFolderError(out_dir, busy.format(_owner(path) or "unknown")) from None


def _tree_files(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() and p.name != _COMPLETE)


def _inside(out_dir: Path, rel: str) -> Path | None:
    """``out_dir / rel`` when it is a file inside ``out_dir`` that is an output (not the lock, progress, ...)."""
    p = out_dir / rel
    try:
        inside = p.resolve().is_relative_to(out_dir.resolve())
    except (OSError, ValueError):
        return None
    return p if inside and Path(rel).parts and Path(rel).parts[0] not in _KEPT and p.is_file() else None


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _earlier_files(out_dir: Path) -> set[str]:
    """The files of the earlier run: ``.ctubes-files``, and the ``files`` of its ``result.json`` (older runs)."""
    names: set[str] = set()
    manifest = _read_json(out_dir / MANIFEST_NAME)
    if isinstance(manifest, list):
        names |= {v for v in manifest if isinstance(v, str)}
    result = _read_json(out_dir / "result.json")
    if isinstance(result, dict) and isinstance(result.get("files"), dict):
        names |= {v for v in result["files"].values() if isinstance(v, str)}
    return names


class Staging:
    """Outputs written beside the run folder's files, then moved into it all at once.

    Parameters
    ----------
    out_dir : Path
        The run folder (held with :func:`folder_lock`).
    """

    def __init__(self, out_dir: Path):
        self.out_dir = Path(out_dir)
        self.dir = self.out_dir / STAGING_NAME

    def begin(self) -> Path:
        """An empty staging folder to write the outputs into."""
        shutil.rmtree(self.dir, ignore_errors=True)
        self.dir.mkdir(parents=True)
        return self.dir

    def abort(self) -> None:
        """Drop what was staged: the run folder stays as it was."""
        shutil.rmtree(self.dir, ignore_errors=True)

    def commit(self) -> list[str]:
        """Move every staged file into the run folder, remove the earlier run's others; the files, sorted."""
        files = _tree_files(self.dir)
        atomic_write_text(self.dir / _COMPLETE, json.dumps(files))  # from here on, the next run finishes it
        return _finish(self.out_dir, self.dir, files)


def _finish(out_dir: Path, staging: Path, files: list[str]) -> list[str]:
    stale = _earlier_files(out_dir) - set(files)
    for rel in files:
        src = staging / rel
        if src.is_file():  # moved already by an interrupted commit
            dest = out_dir / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dest)
    for rel in sorted(stale):
        if (p := _inside(out_dir, rel)) is not None:
            p.unlink(missing_ok=True)
            with contextlib.suppress(OSError):  # a folder of frames left empty
                if p.parent != out_dir and not any(p.parent.iterdir()):
                    p.parent.rmdir()
    atomic_write_text(out_dir / MANIFEST_NAME, json.dumps(files, indent=0) + "\n")
    shutil.rmtree(staging, ignore_errors=True)
    return files


def recover(out_dir: Path) -> None:
    """Tidy a folder a killed run left: finish a complete commit, drop a partial staging folder and the
    temporary files of interrupted atomic writes."""
    staging = out_dir / STAGING_NAME
    complete = staging / _COMPLETE
    if complete.is_file():
        files = _read_json(complete)
        if isinstance(files, list):
            _finish(out_dir, staging, [f for f in files if isinstance(f, str)])
    shutil.rmtree(staging, ignore_errors=True)
    for tmp in [*out_dir.glob(".*.tmp"), *out_dir.glob("checkpoint/.*.tmp")]:
        with contextlib.suppress(OSError):
            tmp.unlink()


@contextlib.contextmanager
def run_folder(out_dir: Path):
    """Create and lock ``out_dir`` and tidy what a killed run left; an :class:`OSError` inside the block (a write
    that failed) becomes a :class:`RunFolderError` naming the file."""
    prepare_folder(out_dir)
    with folder_lock(out_dir):
        try:
            recover(out_dir)
            yield out_dir
        except OSError as exc:
            raise environment_error(exc, out_dir) from None


def write_staged(out_dir: Path, write):
    """``write(folder)`` into a staging folder, then every file it wrote moved into ``out_dir`` at once.

    A failure on the way (a full disk, Ctrl-C, a bug) leaves ``out_dir`` as it was. Returns what ``write`` does.
    """
    staging = Staging(out_dir)
    try:
        result = write(staging.begin())
        staging.commit()
    except BaseException:
        staging.abort()
        raise
    return result


def finished_run(out_dir: Path, name: str) -> dict | None:
    """The ``result.json`` of a finished run of ``name`` in ``out_dir`` (nothing left to resume), else None."""
    if (out_dir / "progress.json").exists():
        return None
    result = _read_json(out_dir / "result.json")
    if isinstance(result, dict) and result.get("design") == name and result.get("status") not in (
            "failed", "interrupted", None):
        return result
    return None
