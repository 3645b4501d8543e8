"""Old import path, kept for one release: use :mod:`ctubes.variants.conenets`."""

from ctubes.variants import conenets as _new
from ctubes.variants.conenets import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
