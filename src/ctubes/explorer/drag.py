"""Dragging a control point's gizmo: previews while it moves, one undo step when it is let go.

Motion events are coalesced: while one update builds, only the newest pending position is kept, so the
view never lags behind the mouse by more than one update. Symmetric partners (:mod:`.symmetry`) move along.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ctubes.explorer.symmetry import images, symmetric_move

__all__ = ["DragController"]


class DragController:
    """The drag of one control point at a time, run on the page's edit queue.

    Parameters
    ----------
    state : ExplorerState
    edits : EditQueue
        Start, motion and end of a drag run there in arrival order.
    ignore : callable returning bool
        True while gizmo events are to be ignored (the server's own writes, an optimization).
    on_input : callable ``(received)``, optional
        Called on the edit queue just before a position is built, with the ``time.monotonic()`` at which
        that position reached the server (the server times its updates from there).

    Attributes
    ----------
    dragging : int or None
        The control point being dragged.
    partners : list or None
        Its symmetric images, fixed for the drag.
    """

    def __init__(self, state, edits, ignore, on_input=None):
        self.state = state
        self.edits = edits
        self.ignore = ignore
        self.on_input = on_input
        self.dragging: int | None = None
        self.partners = None
        self._pending = None
        self._pending_lock = threading.Lock()
        self._build_lock = threading.Lock()

    def on_gizmo(self, k: int, event) -> None:
        """A gizmo event (on viser's event loop): the work goes to the edit queue, never blocking the loop."""
        if self.ignore():
            return
        if event.phase == "start":
            self.edits.submit(self.begin, k)
        elif event.phase == "update":
            with self._pending_lock:
                self._pending = (k, np.array(event.target.position, dtype=float), time.monotonic())
            self.edits.submit(self.drain)
        elif event.phase == "end":
            self.edits.submit(self.end)

    def begin(self, k: int) -> None:
        d = self.state.page
        self.dragging = k
        self.partners = images(d.control_points, k, **d.symmetry_args())

    def end(self) -> None:
        self.drain()
        self.dragging = None
        self.partners = None
        self.state.commit_preview()

    def move(self, k: int, position) -> None:
        """Move control point ``k`` as a drag does (a preview; :meth:`ExplorerState.commit_preview` ends it)."""
        with self._pending_lock:
            self._pending = (int(k), np.asarray(position, dtype=float), time.monotonic())
        self.drain()

    def drain(self) -> None:
        """Build the newest pending position only: older ones are dropped, so the view keeps up with the mouse."""
        with self._build_lock:
            with self._pending_lock:
                item, self._pending = self._pending, None
            if item is None:
                return
            k, pos, received = item
            if self.on_input is not None:
                self.on_input(received)
            d = self.state.page
            Q = symmetric_move(d.control_points, k, pos, partners=self.partners, **d.symmetry_args())
            self.state.preview(control_points=Q)
