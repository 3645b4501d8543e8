"""The explorer's state: the current design, the last good tube, the message, undo and redo.

The state is a :class:`ctubes.explorer.design.Page`: the page's typed
:class:`ctubes.design.model.Design` (what the page shows, Optimize runs and Save
writes) and its tiny view (the selected stage, the term-args drafts).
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
from ctubes.design.model import Design
from ctubes.errors import CTubeError
from ctubes.explorer.design import Page
from ctubes.explorer.edits import edit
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
    page : Page
        The page's Design and view (``.design`` is the Design).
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

    page: Page
    tube: Tube
    error: str | None
    revision: int
    preview: bool
    build_s: float

    @property
    def design(self) -> Design:
        return self.page.design


class ExplorerState:
    """Current design and tube with undo and redo.

    Parameters
    ----------
    design : Design or Page
        In the page's normal form (:func:`ctubes.explorer.design.page_design`); must build, the explorer
        needs one good tube to start from.

    Examples
    --------
    >>> from ctubes.explorer.design import example_design
    >>> s = ExplorerState(example_design("trefoil", M=80))
    >>> s.apply(radius=0.5), s.apply(radius=-1.0), s.page.radius
    (True, False, 0.5)
    >>> "radius" in s.error
    True
    >>> s.undo(), s.design == example_design("trefoil", M=80)
    (True, True)
    >>> s.redo(), s.design.generatrix.circumradius
    (True, 0.5)
    """

    def __init__(self, design: Design | Page):
        page = design if isinstance(design, Page) else Page(design)
        result = build(page)
        self._lock = threading.RLock()
        self.page = page
        self.tube = result.tube
        self.build_s = result.build_s
        self.error: str | None = None
        self.revision = 0
        self._undo: list[Page] = []
        self._redo: list[Page] = []
        self._drag_start: Page | None = None
        self._listeners: list[Callable[[Change], None]] = []
        self._merge_key: str | None = None
        self._merge_at: float | None = None  # when the merged edit arrived (time.monotonic())
        self._last_step: tuple[str | None, float] | None = None  # (merge key, time) of the newest undo step

    # -- listeners ---------------------------------------------------------------------------------
    def subscribe(self, listener: Callable[[Change], None]) -> None:
        """Call ``listener(change)`` after every accepted or rejected change."""
        self._listeners.append(listener)

    def _notify(self, preview: bool) -> None:
        change = Change(self.page, self.tube, self.error, self.revision, preview, self.build_s)
        for listener in list(self._listeners):
            listener(change)

    # -- changes -----------------------------------------------------------------------------------
    @property
    def design(self) -> Design:
        """The page's Design (the single source of truth of the tube on screen)."""
        return self.page.design

    def set_page(self, page: Page) -> None:
        """Replace the page without building or recording a step (a setting that does not change the tube)."""
        with self._lock:
            self.page = page

    def _try(self, new: Page) -> bool:
        try:
            result = build(new)
        except CTubeError as exc:
            self.error = str(exc)
            return False
        self.page, self.tube, self.build_s = new, result.tube, result.build_s
        self.error = None
        self.revision += 1
        return True

    def apply(self, design: Design | Page | Callable | None = None, /, **changes) -> bool:
        """Accept a new design (or ``changes`` to the current one) as one undo step.

        Parameters
        ----------
        design : Design, Page or callable, optional
            The new design, or ``f(current Design) -> new Design or Page`` (e.g.
            :func:`ctubes.explorer.edits.with_M`).
        **changes
            Named controls to change, see :func:`ctubes.explorer.edits.edit`.

        Returns
        -------
        bool
            False if the change was rejected; :attr:`error` then says why.
        """
        with self._lock:
            before = self._drag_start or self.page
            self._drag_start = None
            try:
                new = self._resolve(design, changes)
            except CTubeError as exc:
                self.error = str(exc)
                self._notify(False)
                return False
            ok = self._try(new)
            if ok and new != before:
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
        >>> s.can_undo, s.undo(), s.page.radius, s.can_undo
        (True, True, 0.1, False)
        """
        with self._lock:
            previous, self._merge_key = (self._merge_key, self._merge_at), key
            self._merge_at = at
            try:
                yield self
            finally:
                self._merge_key, self._merge_at = previous

    def _resolve(self, design, changes) -> Page:
        if design is None:
            return edit(self.page, **changes)
        if callable(design) and not isinstance(design, Design | Page):
            design = design(self.design)
        page = design if isinstance(design, Page) else Page(design, self.page.view)
        return edit(page, **changes) if changes else page

    def apply_page(self, fn: Callable[[Page], Page]) -> bool:
        """:meth:`apply` of ``fn(current page)``: the stage controls, which edit the stage the view selects."""
        with self._lock:
            try:
                page = fn(self.page)
            except CTubeError as exc:
                self.error = str(exc)
                self._notify(False)
                return False
            return self.apply(page)

    def preview(self, design: Design | Page | Callable | None = None, /, **changes) -> bool:
        """Show a design without making it an undo step yet (dragging); end with :meth:`commit_preview`."""
        with self._lock:
            if self._drag_start is None:
                self._drag_start = self.page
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
            if start is not None and start != self.page:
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
                current = self.page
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
