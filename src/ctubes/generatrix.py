"""Old import path, kept for one release: use :mod:`ctubes.core.generatrix`."""

from ctubes.core import generatrix as _new
from ctubes.core.generatrix import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
