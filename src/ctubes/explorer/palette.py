"""Old import path, kept for one release: use :mod:`ctubes.viz.palette`."""

from ctubes.viz import palette as _new
from ctubes.viz.palette import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
