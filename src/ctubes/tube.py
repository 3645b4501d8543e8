"""Old import path, kept for one release: use :mod:`ctubes.core.tube`."""

from ctubes.core import tube as _new
from ctubes.core.tube import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
