"""Old import path, kept for one release: use :mod:`ctubes.runs.report`."""

from ctubes.runs import report as _new
from ctubes.runs.report import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
