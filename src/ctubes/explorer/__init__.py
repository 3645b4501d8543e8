"""The real-time design explorer: a viser page to shape, check, optimize and save C-tubes.

``serve(design)`` starts the server on 127.0.0.1 at a free port, prints the URL
and blocks until Ctrl-C; ``start(design)`` returns an :class:`ExplorerServer`
(``.url``, ``.state``, ``.stop()``) for scripts and tests. ``design`` is a design
file, a gallery example name, a built-in curve name, a ``ctubes.design.Design``,
a ``ctubes.optimize.TubeParams`` or a :class:`ctubes.explorer.design.Page` (None: the trefoil).
Besides polygon-generatrix tubes the page shows and edits the two other single-tube
kinds of the gallery: line-network generatrices (Fig. 20, one strip per graph edge) and
double cone-nets (Appendix D). A network of tubes (a ``[network]`` design, Fig. 21) is
refused with a :class:`ctubes.explorer.design.TubeNetworkDesignError` naming ``ctubes run``.
``python -m ctubes.explorer [DESIGN] [--port P] [--open] [--snapshot FILE.html]``
does the same from a shell.

:func:`write_html` writes a self-contained HTML snapshot of a tube (no server,
no network, no WebGL), for the gallery and the README.

Modules: :mod:`.design` (the page's Design and view, read by :class:`Page`), :mod:`.edits` (the controls' edits),
:mod:`.pipeline` (the jitted per-update construction), :mod:`.state` (undo, redo,
last good tube), :mod:`.server` (the viser page, wiring the parts below),
:mod:`.panels` (the controls' layout and messages), :mod:`.scene` (meshes, directrix,
gizmos, lights), :mod:`.drag`, :mod:`.workers` (edit queue, background workers, the
optimize thread), :mod:`.stages` (what Optimize runs), :mod:`.outputs` (flat view,
sheets, Save, Export, downloads), :mod:`.resolve` (what a page starts from),
:mod:`.live_metrics`, :mod:`.flat` (unrolled strips), :mod:`.symmetry`,
:mod:`.files` (design and fabrication files), :mod:`.probe` (the page's latency probe).

>>> from ctubes.explorer import Page, edit, example_design
>>> d = example_design("trefoil", K=18, M=199, radius=0.3)
>>> Page(edit(d, radius=0.4)).radius
0.4
"""

from __future__ import annotations

from ctubes._lazy import lazy_attributes

# Imported on first use, so that `ctubes --help` (which reads the explorer's arguments) starts without JAX.
_LAZY = {"Page": "ctubes.explorer.design", "example_design": "ctubes.explorer.design", "edit": "ctubes.explorer.edits",
         "write_html": "ctubes.viz.snapshot", "start": "ctubes.explorer.server", "serve": "ctubes.explorer.server"}

__getattr__, __dir__ = lazy_attributes(globals(), _LAZY)

__all__ = ["Page", "edit", "example_design", "serve", "start", "write_html"]
