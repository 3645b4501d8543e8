"""Old import path, kept for one release: use :mod:`ctubes.core.metrics`."""

from ctubes.core import metrics as _new
from ctubes.core.metrics import *  # noqa: F401,F403


def __getattr__(name):
    return getattr(_new, name)
