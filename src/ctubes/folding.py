"""Old import path, kept for one release: use :mod:`ctubes.variants.folding`."""

from ctubes.variants import folding as _new
from ctubes.variants.folding import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
