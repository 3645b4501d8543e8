"""Old import path, kept for one release: use :mod:`ctubes.core.spline`."""

from ctubes.core import spline as _new
from ctubes.core.spline import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
