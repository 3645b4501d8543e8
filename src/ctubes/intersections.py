"""Old import path, kept for one release: use :mod:`ctubes.core.intersections`."""

from ctubes.core import intersections as _new
from ctubes.core.intersections import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
