"""Rich display of the core's shapes in Jupyter, through a renderer the package root plugs in.

The core cannot import the picture layers above it (``tests/test_architecture.py``), yet a tube made by
``ctubes.core.tube.build_tube`` should show itself in 3D in a notebook like one made through the package root.
So the root, which every ``import ctubes.x`` runs first, names the renderer here (module and function), and it
is imported only when a notebook asks for a picture: importing ctubes stays cheap.
"""

from __future__ import annotations

import importlib

__all__ = ["html", "register_html"]

_renderer: tuple[str, str] | None = None


def register_html(module: str, function: str) -> None:
    """Name the function that returns a shape's HTML (``function(shape) -> str``), imported on first display."""
    global _renderer
    _renderer = (module, function)


def html(shape) -> str | None:
    """The registered renderer's HTML for ``shape``, or None (Jupyter then shows the plain repr)."""
    if _renderer is None:
        return None
    module, function = _renderer
    return getattr(importlib.import_module(module), function)(shape)
