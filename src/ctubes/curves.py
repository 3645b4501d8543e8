"""Old import path, kept for one release: use :mod:`ctubes.core.curves`."""

from ctubes.core import curves as _new
from ctubes.core.curves import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
