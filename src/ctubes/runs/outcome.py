"""What a run returns and how its records are written: exit codes, :class:`RunOutcome`, JSON of numpy values."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ctubes.io.atomic import atomic_write_text

__all__ = ["EXIT_BAD_INPUT", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_OPTIMIZATION", "STATUSES",
           "TIMING_KEYS", "RunOutcome", "default_out_dir", "exit_code", "jsonable", "worst_status", "write_json"]

from ctubes.design.statuses import (  # noqa: F401  (re-exported: the run's statuses and their exit codes)
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_OPTIMIZATION,
    STATUSES,
    exit_code,
    worst_status,
)

# Fields of result.json that change from run to run (wall-clock times); everything else is reproducible.
TIMING_KEYS = ("time_s", "compile_s", "total_time_s", "output_time_s")


@dataclass
class RunOutcome:
    """What a run produced.

    Attributes
    ----------
    status : str
        One of :data:`STATUSES`: ``ok``, ``stalled``, ``max_iterations``, ``self_intersecting``, ``too_small``,
        ``fabrication_failed``, ``failed`` or ``interrupted``.
    exit_code : int
        :func:`exit_code` of the status (bad input raises :class:`ctubes.errors.CTubeError` before any work).
    out_dir : Path
    result : dict
        The content of ``result.json``.
    message : str
    """

    status: str
    exit_code: int
    out_dir: Path
    result: dict = field(default_factory=dict)
    message: str = ""


class _Log:
    def __init__(self, quiet: bool, stream=None):
        self.quiet = quiet
        self.stream = stream or sys.stderr

    def __call__(self, text: str) -> None:
        if not self.quiet:
            print(text, file=self.stream, flush=True)


def default_out_dir(design, out=None) -> Path:
    """``out`` if given, else ``./ctubes-out/<design name>``."""
    return Path(out) if out is not None else Path("ctubes-out") / design.name


def jsonable(v):
    """``v`` with numpy arrays, scalars and paths turned into JSON values (non-finite floats become null)."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, np.bool_ | bool):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating | float):
        f = float(v)
        return f if np.isfinite(f) else None
    if isinstance(v, Path):
        return str(v)
    return v


def write_json(path, data) -> None:
    atomic_write_text(path, json.dumps(jsonable(data), indent=2, sort_keys=False) + "\n")



_jsonable = jsonable
