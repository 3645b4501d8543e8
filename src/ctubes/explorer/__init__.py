"""The real-time design explorer: a viser page to shape, check, optimize and save C-tubes.

``serve(design)`` starts the server on 127.0.0.1 at a free port, prints the URL
and blocks until interrupted; ``start(design)`` returns an
:class:`ExplorerServer` for scripts and tests. :func:`write_html` writes a
self-contained HTML snapshot of a tube, viewable without a server.
"""

from __future__ import annotations

from .design import ExplorerDesign, example_design
from .snapshot import write_html


def start(*args, **kwargs):
    """Start the explorer without blocking, see :func:`ctubes.explorer.server.start`."""
    from .server import start as _start

    return _start(*args, **kwargs)


def serve(*args, **kwargs):
    """Start the explorer and block, see :func:`ctubes.explorer.server.serve`."""
    from .server import serve as _serve

    return _serve(*args, **kwargs)


__all__ = ["ExplorerDesign", "example_design", "serve", "start", "write_html"]
