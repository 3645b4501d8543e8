"""Old import path, kept for one release: use :mod:`ctubes.viz.snapshot`."""

from ctubes.viz import snapshot as _new
from ctubes.viz.snapshot import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
