"""What a run can end with: every status, its exit code and what it means (``result.json`` ``status``).

Kept with the design files because ``docs/design-files.md`` documents them; :mod:`ctubes.runs.outcome` and the
``ctubes`` command use them.
"""

from __future__ import annotations

__all__ = ["EXIT_BAD_INPUT", "EXIT_ENVIRONMENT", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_OPTIMIZATION", "STATUSES",
           "exit_code", "worst_status"]

EXIT_OK, EXIT_BAD_INPUT, EXIT_OPTIMIZATION, EXIT_INTERRUPTED = 0, 2, 3, 130
#: The machine, not the input (``EX_IOERR`` of sysexits.h): see :mod:`ctubes.runs.folder`.
EXIT_ENVIRONMENT = 74

#: Every status a run ends with (``result.json`` ``status``, the summary, ``--json``), its exit code and
#: what it means. A run's status is the worst of its stages' and of what writing the outputs found.
STATUSES = {
    "ok": (EXIT_OK, "every stage converged, the tube does not intersect itself and every requested file was "
                    "written"),
    "stalled": (EXIT_OK, "a stage's line search could not lower the objective further before its tolerances "
                         "were met: the state is usable but not a verified minimum; every file was written"),
    "max_iterations": (EXIT_OK, "a stage stopped at its iteration limit before meeting its tolerances "
                                "(raise stages.max_iterations or drop --max-iterations); every file was written"),
    "self_intersecting": (EXIT_OK, "the optimized tube has intersecting quads (see `self_intersections`): every "
                                   "file was written, but the strips would collide once assembled; check the "
                                   "design before cutting"),
    "too_small": (EXIT_OPTIMIZATION, "the narrowest strip of the built tube is under fabrication.min_strip_width: "
                                     "no strip files were written (give the design a size in [units])"),
    "fabrication_failed": (EXIT_OPTIMIZATION, "the tube was optimized and written, but the requested strip files "
                                              "could not be made (the message says why)"),
    "failed": (EXIT_OPTIMIZATION, "a stage failed or diverged; the last good state is in design.lock.toml"),
    "interrupted": (EXIT_INTERRUPTED, "stopped by Ctrl-C; continue with --resume"),
    "environment": (EXIT_ENVIRONMENT, "the run folder could not be written: read-only, a file, on a full disk or in "
                                      "use by another run (the message names the path); nothing of an earlier run "
                                      "in it is lost, and --resume continues from the last checkpoint"),
    "bad_input": (EXIT_BAD_INPUT, "refused before any work: the message names the file, the key and what was "
                                  "expected"),
}
# worst first: a run's status is the first of these that applies
_PRECEDENCE = ("failed", "interrupted", "fabrication_failed", "too_small", "self_intersecting", "max_iterations",
               "stalled", "ok")


def exit_code(status: str) -> int:
    """The exit code of a run status (:data:`STATUSES`).

    >>> exit_code("ok"), exit_code("max_iterations"), exit_code("self_intersecting"), exit_code("failed")
    (0, 0, 0, 3)
    """
    return STATUSES[status][0]


def worst_status(*statuses: str) -> str:
    """The worst of run statuses; a stage's ``converged`` counts as ``ok``.

    >>> worst_status("ok", "max_iterations", "stalled")
    'max_iterations'
    """
    named = ["ok" if s == "converged" else s for s in statuses if s]
    return min(named, key=_PRECEDENCE.index, default="ok")
