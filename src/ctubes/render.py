"""Old import path, kept for one release: use :mod:`ctubes.viz.render`."""

from ctubes.viz import render as _new
from ctubes.viz.render import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
