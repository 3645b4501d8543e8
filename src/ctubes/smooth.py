"""Old import path, kept for one release: use :mod:`ctubes.variants.smooth`."""

from ctubes.variants import smooth as _new
from ctubes.variants.smooth import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
