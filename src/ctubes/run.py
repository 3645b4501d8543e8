"""Old import path, kept for one release: use :mod:`ctubes.runs.pipeline`."""

from ctubes.runs import pipeline as _new
from ctubes.runs.pipeline import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
