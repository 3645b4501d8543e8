"""Old import path, kept for one release: use :mod:`ctubes.core.mtube`."""

from ctubes.core import mtube as _new
from ctubes.core.mtube import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
