"""Old import path, kept for one release: use :mod:`ctubes.core.construction`."""

from ctubes.core import construction as _new
from ctubes.core.construction import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
