"""Old import path, kept for one release: use :mod:`ctubes.variants.line_network`."""

from ctubes.variants import line_network as _new
from ctubes.variants.line_network import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
