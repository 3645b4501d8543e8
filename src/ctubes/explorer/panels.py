"""The explorer page's side panel: its layout, its messages, and putting a design's values back into it.

:class:`Panels` builds the controls (History; tabs Design, Optimize, Flat, Files) and holds their handles;
the server wires them to the state (:mod:`ctubes.explorer.server`). The status boxes carry ids and
``data-*`` attributes that the browser tests and the latency probe read.

>>> status_html("ctubes-files", "saved a.toml", "#1a7f37", ok="true")
'<div id="ctubes-files" data-ok="true" style="color:#1a7f37;font-size:12px">saved a.toml</div>'
"""

from __future__ import annotations

import base64
import html
import json

import numpy as np

from ctubes.explorer.design import APEX_MODES, NORMAL_MODES, SYMMETRIES
from ctubes.explorer.scene import LIGHTING
from ctubes.explorer.stages import NETWORK_TERMS, OPTIMIZE_UNAVAILABLE, WEIGHT_TERMS, term_args_hint

__all__ = ["NO_ERROR_HTML", "Panels", "TERMS_WITH_ARGS", "feature_note", "status_html"]


def _terms_with_args() -> tuple[str, ...]:
    try:
        from ctubes.optimize.terms import TERMS
    except ImportError:  # no optimizer: no Optimize tab to fill
        return ()
    return tuple(t for t in WEIGHT_TERMS if TERMS[t].args)


#: Terms with an "<term> args" box (those whose registry entry has arguments), in the page's order.
TERMS_WITH_ARGS = _terms_with_args()
#: The controls that change the design; they are locked while an optimization runs (issue 13 bug C).
DESIGN_CONTROLS = ("sides", "radius", "theta", "K", "M", "apex_mode", "apex_value", "normal_mode", "symmetry",
                   "symmetry_order", "stage", "max_iterations", "undo_button", "redo_button")

NO_ERROR_HTML = '<div id="ctubes-error"></div>'
_STATUS_COLORS = {"failed": "#d1242f", "running": "#0969da", "unavailable": "#888"}


def status_html(element_id: str, text: str, color: str, **data) -> str:
    """A 12 px status line ``<div id=element_id data-...>`` with ``text`` escaped."""
    attrs = "".join(f' data-{k}="{v}"' for k, v in data.items())
    return f'<div id="{element_id}"{attrs} style="color:{color};font-size:12px">{html.escape(text)}</div>'


def feature_note(d) -> str:
    """The note above the generatrix controls for a line network or a double cone-net (empty for a tube)."""
    if d.kind == "line_network":
        E = len(d.edges)
        degree = int(np.bincount(np.asarray(d.edges).ravel(), minlength=d.N).max())
        text = (f"Line-network generatrix (Fig. 20): {d.N} vertices, {E} edges, one strip per edge, up to "
                f"{degree} strips per gluing curve. ")
        if d.network_preset is not None:
            text += "sides rebuilds the hollow-beam preset; radius scales it."
        else:
            text += "sides is off (the graph is given by points and edges); radius scales it."
    elif d.kind == "cone_net":
        text = (f"Double cone-net (Appendix D): {d.N} apices; the cross-section lies on the axes towards them and "
                f"the planes contain the axes, so sides, rotation and plane normals are off; radius scales "
                f"the lengths.")
    else:
        return '<div id="ctubes-feature"></div>'
    return (f'<div id="ctubes-feature" data-kind="{d.kind}" style="font-size:12px;color:#555">'
            f"{html.escape(text)}</div>")


class Panels:
    """The controls of one page, built in ``gui`` for design ``d``.

    Parameters
    ----------
    gui : viser.GuiApi
    d : ctubes.explorer.design.Page
    stage_names : list of str
        The stage dropdown's options (:func:`ctubes.explorer.stages.stage_names`).
    out_dir : Path
        The default folder of Save and Export.
    size : float
        The design's extent (the radius box's step is a thousandth of it).
    """

    def __init__(self, gui, d, stage_names: list[str], out_dir, size: float):
        gui.configure_theme(control_width="large")
        self.error_html = gui.add_html(NO_ERROR_HTML)
        self.lock_html = gui.add_html('<div id="ctubes-locked" data-locked="false"></div>')
        self.metrics_html = gui.add_html("")
        with gui.add_folder("History"):
            self.undo_button = gui.add_button("Undo", icon=None, disabled=True)
            self.redo_button = gui.add_button("Redo", disabled=True)
        tabs = gui.add_tab_group()
        with tabs.add_tab("Design"):
            with gui.add_folder("Generatrix"):
                self.feature_html = gui.add_html(feature_note(d))
                self.sides = gui.add_slider("sides", 2, max(12, d.sides_shown), 1, int(d.sides_shown))
                self.radius = gui.add_number("radius", float(d.radius), step=size * 1e-3)
                self.theta = gui.add_slider("rotation (deg)", -180.0, 180.0, 1.0, float(d.theta))
            with gui.add_folder("Directrix"):
                self.K = gui.add_slider("K", 3 if d.closed else 2, max(60, d.K), 1, int(d.K))
                self.M = gui.add_number("M", int(d.M), step=1)
                self.show_handles = gui.add_checkbox("drag handles", True)
            with gui.add_folder("View", expand_by_default=False):
                self.lighting = gui.add_dropdown("lighting", tuple(LIGHTING), initial_value="fast")
            with gui.add_folder("Construction"):
                self.apex_mode = gui.add_dropdown("apex mode", APEX_MODES, initial_value=d.apex_mode)
                self.apex_value = gui.add_slider("apex value", 0.0, 2.0, 0.01, float(d.apex_value))
                self.normal_mode = gui.add_dropdown("plane normals", NORMAL_MODES, initial_value=d.normal_mode)
                self.symmetry = gui.add_dropdown("symmetry", SYMMETRIES, initial_value=d.symmetry)
                self.symmetry_order = gui.add_slider("symmetry order", 2, 12, 1, int(d.symmetry_order))
        with tabs.add_tab("Optimize"):
            stages = stage_names
            self.stage = gui.add_dropdown("stage", stages, initial_value=d.stage if d.stage in stages else stages[0])
            self.max_iterations = gui.add_number("max iterations", 200, min=1, step=1)
            self.update_every = gui.add_number("view every (iterations)", 5, min=1, step=1)
            with gui.add_folder("Term weights"):
                self.terms_html = gui.add_html('<div id="ctubes-terms"></div>')
                self.weights, self.term_args = {}, {}
                for name in WEIGHT_TERMS:
                    self.weights[name] = gui.add_number(name, float(d.weights.get(name, 0.0)), min=0.0, step=0.1)
                    if name in TERMS_WITH_ARGS:
                        self.term_args[name] = gui.add_text(f"{name} args", json.dumps(d.term_args.get(name, {})),
                                                            hint=term_args_hint(name))
            self.optimize_button = gui.add_button("Optimize", color="green")
            self.stop_button = gui.add_button("Stop", color="red", disabled=True)
            self.optimize_html = gui.add_html('<div id="ctubes-optimize">idle</div>')
        with tabs.add_tab("Flat"):
            self.flat_auto = gui.add_checkbox("update after each change", True)
            self.flat_refresh = gui.add_button("Refresh flat view")
            self.flat_image = gui.add_image(np.full((8, 8, 3), 255, dtype=np.uint8), label="unrolled strips",
                                            format="png")
            self.sheets_button = gui.add_button("Lay out on sheets (fabrication)")
            self.sheets_cancel = gui.add_button("Cancel layout")
            self.sheets_html = gui.add_html('<div id="ctubes-sheets"></div>')
        with tabs.add_tab("Files"):
            self.save_path = gui.add_text("design file", str(out_dir / f"{d.name}.toml"))
            self.export_dir = gui.add_text("export folder", str(out_dir / f"{d.name}-fabrication"))
            self.save_button = gui.add_button("Save design")
            self.export_button = gui.add_button("Export fabrication files")
            self.download_design = gui.add_button("Download design file")
            self.download_export = gui.add_button("Download fabrication files (zip)")
            self.download_snapshot = gui.add_button("Download HTML snapshot")
            self.files_html = gui.add_html('<div id="ctubes-files"></div>')

    def disable_for_kind(self, d) -> tuple[str, str] | None:
        """Disable the controls a line network's or double cone-net's construction ignores (see the note).

        Returns the optimize status to show for the kind, or None for a polygon tube.
        """
        if d.kind == "tube":
            return None
        if d.kind == "cone_net":
            # N is one vertex per apex, the cross-section lies on the axes and the planes contain them.
            self._kind_off = [self.sides, self.theta, self.normal_mode]
            for handle in self._kind_off:
                handle.disabled = True
            self.optimize_button.disabled = True
            return "unavailable", OPTIMIZE_UNAVAILABLE[d.kind]
        if d.network_preset is None:
            self._kind_off = [self.sides]
            self.sides.disabled = True
        return "idle", ("line network: only terms summed over gluing curves or the directrix are offered ("
                        + ", ".join(NETWORK_TERMS) + ")")

    def sync(self, d, can_undo: bool, can_redo: bool) -> None:
        """Show design ``d``'s values (clipped to the controls' ranges) and the history buttons' states.

        The caller holds the echo guard: viser reports these writes as updates without a client.
        """
        self.sides.value = int(min(d.sides_shown, self.sides.max))
        self.radius.value = float(d.radius)
        self.theta.value = float(np.clip(d.theta, -180, 180))
        self.K.value = int(min(d.K, self.K.max))
        self.M.value = int(d.M)
        self.apex_mode.value = d.apex_mode
        self.apex_value.value = float(np.clip(d.apex_value, 0.0, 2.0))
        self.normal_mode.value = d.normal_mode
        self.symmetry.value = d.symmetry
        self.symmetry_order.value = int(d.symmetry_order)
        if d.stage in self.stage.options:
            self.stage.value = d.stage
        for name, handle in self.weights.items():
            handle.value = float(d.weights.get(name, 0.0))
        for name, handle in self.term_args.items():
            handle.value = json.dumps(d.term_args.get(name, {}))
        self.max_iterations.value = int(d.max_iterations)
        self.undo_button.disabled = not can_undo
        self.redo_button.disabled = not can_redo

    def design_controls(self) -> list:
        """The handles of :data:`DESIGN_CONTROLS`, the weights and the term-args boxes."""
        return ([getattr(self, n) for n in DESIGN_CONTROLS] + list(self.weights.values())
                + list(self.term_args.values()))

    def lock_design(self, locked: bool, can_undo: bool = False, can_redo: bool = False) -> None:
        """Lock (disable) the design controls while an optimization runs, with a visible note; unlock after."""
        off = {id(h) for h in getattr(self, "_kind_off", ())}
        for handle in self.design_controls():
            handle.disabled = locked or id(handle) in off
        if not locked:
            self.undo_button.disabled = not can_undo
            self.redo_button.disabled = not can_redo
        text = "design controls are locked while the optimization runs (Stop to edit)" if locked else ""
        self.lock_html.content = status_html("ctubes-locked", text, "#9a6700", locked=str(locked).lower())

    def show_inactive_terms(self, inactive: dict) -> None:
        """Mark the terms that cannot act on the stage's variables (``{term: why}``)."""
        text = "; ".join(f"{t}: no effect, {why}" for t, why in inactive.items())
        self.terms_html.content = status_html("ctubes-terms", text, "#888", inactive=",".join(inactive))

    # -- messages ----------------------------------------------------------------------------------
    def show_error(self, text: str | None) -> None:
        """The rejected change's message under the title, or nothing (``None``)."""
        self.error_html.content = NO_ERROR_HTML if text is None else status_html("ctubes-error", text, "#d1242f")

    def show_optimize_status(self, status: str, text: str) -> None:
        color = _STATUS_COLORS.get(status, "#1a7f37")
        self.optimize_html.content = status_html("ctubes-optimize", text, color, status=status)

    def show_files_message(self, text: str, ok: bool = True) -> None:
        self.files_html.content = status_html("ctubes-files", text, "#1a7f37" if ok else "#d1242f",
                                              ok=str(ok).lower())

    def show_flat_failed(self, text: str) -> None:
        self.files_html.content = f'<div style="color:#d1242f">flat view failed: {html.escape(text)}</div>'

    @property
    def sheets_state(self) -> str:
        """The sheets box's state: ``""``, ``"running"``, ``"done"``, ``"failed"`` or ``"cancelled"``."""
        content = self.sheets_html.content
        start = content.find('data-state="')
        return "" if start < 0 else content[start + 12:content.index('"', start + 12)]

    def show_sheets_running(self, elapsed_s: float = 0.0) -> None:
        self.sheets_html.content = (f'<div id="ctubes-sheets" data-state="running" style="font-size:12px">laying out '
                                    f'... {elapsed_s:.0f} s (Cancel layout drops it)</div>')

    def show_sheets_cancelled(self) -> None:
        self.sheets_html.content = ('<div id="ctubes-sheets" data-state="cancelled" style="font-size:12px;color:#888">'
                                    'sheet layout cancelled</div>')

    def show_sheets_failed(self, text: str) -> None:
        self.sheets_html.content = (f'<div id="ctubes-sheets" data-state="failed" style="color:#d1242f;'
                                    f'font-size:12px">sheet layout failed: {html.escape(text)}</div>')

    def show_sheets(self, png: bytes, result, assembly: bytes) -> None:
        """The sheets (scrolled sideways) and the assembly map of a ``ctubes.fabrication`` layout."""
        data = base64.b64encode(png).decode("ascii")
        where = base64.b64encode(assembly).decode("ascii")
        summary = (f"{result.sheets} sheet(s), {result.segments} part(s) from {result.chains} chain(s) of "
                   f"{result.strips} strips; scroll sideways")
        self.sheets_html.content = (
            f'<div id="ctubes-sheets" data-state="done" data-sheets="{result.sheets}" style="font-size:12px">'
            f'{html.escape(summary)}<div style="overflow-x:auto;border:1px solid #ddd;background:#fff">'
            f'<img alt="sheets" src="data:image/png;base64,{data}" style="height:300px;max-width:none"></div>'
            f'<div style="margin-top:4px">where each part goes:</div>'
            f'<img alt="assembly" src="data:image/png;base64,{where}" style="width:100%;border:1px solid #ddd">'
            f'</div>')
