"""What the page's Flat and Files tabs produce: the flat view, sheets, Save, Export and the downloads.

The files themselves are written by :mod:`ctubes.explorer.files`; here their results and failures
become messages in the page, so a failing write never reaches the server's event loop.
"""

from __future__ import annotations

import threading
import time
from io import BytesIO
from pathlib import Path

import numpy as np

from ctubes.errors import CTubeError
from ctubes.explorer.files import design_text, export_fabrication, save_design, sheets_png, zip_files
from ctubes.explorer.flat import flat_view_png
from ctubes.viz.snapshot import snapshot_html

__all__ = ["PageOutputs"]


class PageOutputs:
    """The outputs of one page.

    Parameters
    ----------
    state : ExplorerState
        The design and tube written.
    panels : Panels
        Where the paths are read from and the messages and images shown.
    base : ctubes.design.Design or None
        The design file the page started from (its stages, fabrication and units are reused).

    Attributes
    ----------
    last_saved : Path or None
    last_export : dict or None
        The files of the last export.
    """

    def __init__(self, state, panels, base):
        self.state = state
        self.panels = panels
        self.base = base
        self.last_saved: Path | None = None
        self.last_export: dict | None = None
        self._sheets_run = 0  # the current layout's number; a cancelled or superseded one is ignored
        self._sheets_lock = threading.Lock()

    def save(self, path=None) -> Path | None:
        """Write the design file (the TOML the CLI reads); the path defaults to the page's field."""
        path = Path(path or self.panels.save_path.value)
        try:
            save_design(self.state.design, path, self.base)
        except (CTubeError, OSError) as exc:
            self.panels.show_files_message(f"save failed: {exc}", ok=False)
            return None
        self.last_saved = path
        self.panels.show_files_message(f"saved {path}")
        return path

    def export(self, out_dir=None) -> dict | None:
        """Write the fabrication files; the folder defaults to the page's field."""
        out_dir = Path(out_dir or self.panels.export_dir.value)
        try:
            files = export_fabrication(self.state.tube, out_dir, self.base)
        except (CTubeError, OSError) as exc:
            self.panels.show_files_message(f"export failed: {exc}", ok=False)
            return None
        self.last_export = files
        self.panels.show_files_message(f"exported {len(files)} files to {out_dir}")
        return files

    def download_design(self, client) -> None:
        try:
            text = design_text(self.state.design, self.base)
        except CTubeError as exc:
            self.panels.show_files_message(f"download failed: {exc}", ok=False)
            return
        if client is not None:
            client.send_file_download(f"{self.state.design.name}.toml", text.encode("utf-8"),
                                      save_immediately=True)

    def download_export(self, client) -> None:
        files = self.export()
        if files and client is not None:
            client.send_file_download(f"{self.state.design.name}-fabrication.zip", zip_files(files),
                                      save_immediately=True)

    def download_snapshot(self, client) -> None:
        if client is not None:
            html = snapshot_html(self.state.tube, title=self.state.design.name)
            client.send_file_download(f"{self.state.design.name}.html", html.encode("utf-8"),
                                      save_immediately=True)

    def update_flat(self) -> None:
        """Redraw the unrolled strips of the current tube."""
        try:
            tube = self.state.tube
            png = flat_view_png(tube.vertices, tube.closed_generatrix, getattr(tube, "edges", None))
        except (ValueError, FloatingPointError, ZeroDivisionError) as exc:
            self.panels.show_flat_failed(str(exc))
            return
        from PIL import Image

        self.panels.flat_image.image = np.asarray(Image.open(BytesIO(png)).convert("RGB"))

    def update_sheets(self) -> bool:
        """Lay the current tube out on sheets with ``ctubes.fabrication`` and show them (labels included).

        The page shows the elapsed time while it runs (a layout at M = 2000 takes a minute); :meth:`cancel_sheets`
        drops it at once: its result is not shown, even if it arrives later. False if it failed or was cancelled.
        """
        with self._sheets_lock:
            self._sheets_run += 1
            run = self._sheets_run
        self.panels.show_sheets_running(0.0)
        done = threading.Event()
        threading.Thread(target=self._tick, args=(run, done, time.monotonic()), name="ctubes-explorer-sheets-clock",
                         daemon=True).start()
        try:
            png, result, assembly = sheets_png(self.state.tube, self.base, assembly=True)
        except (CTubeError, OSError) as exc:
            with self._sheets_lock:
                if run == self._sheets_run:
                    self.panels.show_sheets_failed(str(exc))
            return False
        finally:
            done.set()
        with self._sheets_lock:
            if run != self._sheets_run:
                return False
            self.panels.show_sheets(png, result, assembly)
        return True

    def cancel_sheets(self) -> bool:
        """Drop the running layout (see :meth:`update_sheets`); False if none runs."""
        with self._sheets_lock:
            running = self.panels.sheets_state == "running"
            self._sheets_run += 1
            if running:
                self.panels.show_sheets_cancelled()
        return running

    def _tick(self, run: int, done: threading.Event, t0: float) -> None:
        while not done.wait(1.0):
            with self._sheets_lock:
                if run != self._sheets_run:
                    return
                self.panels.show_sheets_running(time.monotonic() - t0)
