"""The explorer's state: the current design, the last good tube, the message, undo and redo.

Every change goes through :meth:`ExplorerState.apply`: the new design is built;
if that fails with a :class:`ctubes.errors.CTubeError` the message is kept for
the page and the last good design and tube stay, so bad input never loses the
tube on screen. Drags call :meth:`preview` for every motion event and
:meth:`commit_preview` once at the end, so one drag is one undo step.
Thread safe: viser runs callbacks in a thread pool.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from ctubes.core.tube import Tube
from ctubes.errors import CTubeError
from ctubes.explorer.design import ExplorerDesign
from ctubes.explorer.pipeline import build

__all__ = ["Change", "ExplorerState", "HISTORY_LIMIT", "UNDO_MERGE_S"]

#: Undo steps kept.
HISTORY_LIMIT = 200
#: Applies of one control less than this many seconds apart are one undo step (a slider dragged through values).
UNDO_MERGE_S = 1.0


@dataclass(frozen=True)
class Change:
    """What a listener is told after the state changed.

    Attributes
    ----------
    design : ExplorerDesign
    tube : ctubes.Tube
    error : str or None
        The message of the last rejected change, None if the last change was accepted.
    revision : int
        Increases by one on every accepted change, preview or not.
    preview : bool
        True while dragging (not yet an undo step).
    build_s : float
        Construction time of this tube, seconds.
    """

    design: ExplorerDesign
    tube: Tube
    error: str | None
    revision: int
    preview: bool
    build_s: float


class ExplorerState:
    """Current design and tube with undo and redo.

    Parameters
    ----------
    design : ExplorerDesign
        Must build; the explorer needs one good tube to start from.

    Examples
    --------
    >>> from ctubes.explorer.design import example_design
    >>> s = ExplorerState(example_design("trefoil", M=80))
    >>> s.apply(radius=0.5), s.apply(radius=-1.0), s.design.radius
    (True, False, 0.5)
    >>> "radius" in s.error
    True
    >>> s.undo(), s.design.radius == example_design("trefoil").radius
    (True, True)
    >>> s.redo(), s.design.radius
    (True, 0.5)
    """

    def __init__(self, design: ExplorerDesign):
        result = build(design)
        self._lock = threading.RLock()
        self.design = design
        self.tube = result.tube
        self.build_s = result.build_s
        self.error: str | None = None
        self.revision = 0
        self._undo: list[ExplorerDesign] = []
        self._redo: list[ExplorerDesign] = []
        self._drag_start: ExplorerDesign | None = None
        self._listeners: list[Callable[[Change], None]] = []
        self._merge_key: str | None = None
        self._merge_at: float | None = None  # when the merged edit arrived (time.monotonic())
        self._last_step: tuple[str | None, float] | None = None  # (merge key, time) of the newest undo step

    # -- listeners ---------------------------------------------------------------------------------
    def subscribe(self, listener: Callable[[Change], None]) -> None:
        """Call ``listener(change)`` after every accepted or rejected change."""
        self._listeners.append(listener)

    def _notify(self, preview: bool) -> None:
        change = Change(self.design, self.tube, self.error, self.revision, preview, self.build_s)
        for listener in list(self._listeners):
            listener(change)

    # -- changes -----------------------------------------------------------------------------------
    def _try(self, new: ExplorerDesign) -> bool:
        try:
            result = build(new)
        except CTubeError as exc:
            self.error = str(exc)
            return False
        self.design, self.tube, self.build_s = new, result.tube, result.build_s
        self.error = None
        self.revision += 1
        return True

    def apply(self, design: ExplorerDesign | Callable | None = None, /, **changes) -> bool:
        """Accept a new design (or ``changes`` to the current one) as one undo step.

        Parameters
        ----------
        design : ExplorerDesign or callable, optional
            The new design, or ``f(current) -> new`` (e.g. :func:`ctubes.explorer.design.with_M`).
        **changes
            Fields to replace, checked by :func:`ctubes.explorer.design.check_design`.

        Returns
        -------
        bool
            False if the change was rejected; :attr:`error` then says why.
        """
        with self._lock:
            before = self._drag_start or self.design
            self._drag_start = None
            try:
                new = self._resolve(design, changes)
            except CTubeError as exc:
                self.error = str(exc)
                self._notify(False)
                return False
            ok = self._try(new)
            if ok and not new.equal(before):
                now, key = self._merge_at or time.monotonic(), self._merge_key
                last = self._last_step
                extends = (key is not None and last is not None and last[0] == key and now - last[1] < UNDO_MERGE_S
                           and bool(self._undo))
                if not extends:
                    self._undo.append(before)
                    del self._undo[:-HISTORY_LIMIT]
                self._redo.clear()
                self._last_step = (key, now)
            self._notify(False)
            return ok

    @contextlib.contextmanager
    def merging(self, key: str, at: float | None = None):
        """Applies made inside this block with the same ``key`` extend the previous undo step.

        Only while they come less than :data:`UNDO_MERGE_S` apart and nothing else was done between
        them: a slider dragged through twenty values is one undo step, two separate moves are two.
        ``at`` is when the edit arrived (``time.monotonic()``, default now): the gap is measured between
        arrivals, so a drag stays one step however slow each value is to apply (issue 13 bug G).

        >>> from ctubes.explorer.design import example_design
        >>> s = ExplorerState(example_design("circle", K=8, M=40, radius=0.1))
        >>> with s.merging("radius"):
        ...     _ = [s.apply(radius=r) for r in (0.2, 0.25, 0.3)]
        >>> s.can_undo, s.undo(), s.design.radius, s.can_undo
        (True, True, 0.1, False)
        """
        with self._lock:
            previous, self._merge_key = (self._merge_key, self._merge_at), key
            self._merge_at = at
            try:
                yield self
            finally:
                self._merge_key, self._merge_at = previous

    def _resolve(self, design, changes) -> ExplorerDesign:
        if design is None:
            return self.design.replace(**changes)
        if callable(design) and not isinstance(design, ExplorerDesign):
            design = design(self.design)
        return design.replace(**changes) if changes else design

    def preview(self, design: ExplorerDesign | Callable | None = None, /, **changes) -> bool:
        """Show a design without making it an undo step yet (dragging); end with :meth:`commit_preview`."""
        with self._lock:
            if self._drag_start is None:
                self._drag_start = self.design
            try:
                new = self._resolve(design, changes)
            except CTubeError as exc:
                self.error = str(exc)
                self._notify(True)
                return False
            ok = self._try(new)
            self._notify(True)
            return ok

    def commit_preview(self) -> None:
        """Make the previews since the last commit one undo step."""
        with self._lock:
            start, self._drag_start = self._drag_start, None
            self._last_step = None
            if start is not None and not start.equal(self.design):
                self._undo.append(start)
                del self._undo[:-HISTORY_LIMIT]
                self._redo.clear()
            self._notify(False)

    def undo(self) -> bool:
        """Go back one step; False if there is nothing to undo."""
        return self._step(self._undo, self._redo)

    def redo(self) -> bool:
        """Redo one undone step; False if there is nothing to redo."""
        return self._step(self._redo, self._undo)

    def _step(self, source: list, target: list) -> bool:
        with self._lock:
            self._drag_start = None
            self._last_step = None
            while source:
                design = source.pop()
                current = self.design
                if self._try(design):
                    target.append(current)
                    self._notify(False)
                    return True
            return False

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)
