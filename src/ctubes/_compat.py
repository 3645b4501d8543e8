"""Old import paths, kept for one release: ``ctubes.construction`` is ``ctubes.core.construction``, and so on.

Before the package was layered (``core/``, ``variants/``, ``viz/``, ``runs/``) these modules lived at the top of
the package. A meta-path finder maps each old name onto the module at its new path (the same module object, so
``ctubes.run.run_design is ctubes.runs.pipeline.run_design``), with a :class:`DeprecationWarning` naming the new
path. Nothing inside the package uses the old names (``tests/test_architecture.py`` checks it).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

__all__ = ["OLD_PATHS", "install"]

OLD_PATHS = {
    "ctubes.curves": "ctubes.core.curves",
    "ctubes.spline": "ctubes.core.spline",
    "ctubes.generatrix": "ctubes.core.generatrix",
    "ctubes.construction": "ctubes.core.construction",
    "ctubes.mtube": "ctubes.core.mtube",
    "ctubes.metrics": "ctubes.core.metrics",
    "ctubes.tube": "ctubes.core.tube",
    "ctubes.intersections": "ctubes.core.intersections",
    "ctubes.smooth": "ctubes.variants.smooth",
    "ctubes.conenets": "ctubes.variants.conenets",
    "ctubes.folding": "ctubes.variants.folding",
    "ctubes.networkgen": "ctubes.variants.line_network",
    "ctubes.render": "ctubes.viz.render",
    "ctubes.report": "ctubes.runs.report",
    "ctubes.run": "ctubes.runs.pipeline",
    "ctubes.explorer.snapshot": "ctubes.viz.snapshot",
    "ctubes.explorer.palette": "ctubes.viz.palette",
}


class _Alias(importlib.abc.Loader):
    def __init__(self, new: str):
        self.new = new

    def create_module(self, spec):
        warnings.warn(f"{spec.name} moved to {self.new}; the old path goes in the next release",
                      DeprecationWarning, stacklevel=3)
        return importlib.import_module(self.new)

    def exec_module(self, module):
        pass  # already executed under its new name


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        new = OLD_PATHS.get(fullname)
        if new is None:
            return None
        return importlib.util.spec_from_loader(fullname, _Alias(new))


def install() -> None:
    """Put the finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
