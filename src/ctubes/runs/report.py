"""The run report: ``history.png`` (objective terms over iterations) and a self-contained ``report.html``.

The HTML embeds the pictures as data URIs, so the file can be mailed on its own; it
links the other outputs by relative path.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

from ctubes.io.atomic import atomic_write_bytes, atomic_write_text

__all__ = [
    "FEATURE_KEYS", "history_png", "history_series", "report_html", "view_iframe", "VIEW_MAX_COORDINATES",
    "write_history_plot", "write_report",
]


def history_series(records: list[dict]) -> tuple[list[int], dict[str, list[float]], list[int]]:
    """Concatenate the stages' histories.

    Returns
    -------
    x : list of int
        Global iteration number.
    series : dict
        ``objective`` and every term name to its values (NaN where a stage lacks it).
    boundaries : list of int
        Global iteration where each stage after the first starts.

    Examples
    --------
    >>> recs = [{"history": [{"iteration": 0, "objective": 2.0, "terms": {"closure": 1.0}},
    ...                      {"iteration": 1, "objective": 1.0, "terms": {"closure": 0.5}}]}]
    >>> x, s, b = history_series(recs)
    >>> x, s["closure"], b
    ([0, 1], [1.0, 0.5], [])
    """
    x: list[int] = []
    names: list[str] = ["objective"]
    rows: list[dict] = []
    boundaries: list[int] = []
    for n, rec in enumerate(records):
        if n and x:
            boundaries.append(len(x))
        for h in rec.get("history") or []:
            row = {"objective": h.get("objective")}
            row.update(h.get("terms") or {})
            for k in row:
                if k not in names:
                    names.append(k)
            rows.append(row)
            x.append(len(x))
    nan = float("nan")
    series = {k: [float(r[k]) if r.get(k) is not None else nan for r in rows] for k in names}
    return x, series, boundaries


def write_history_plot(records: list[dict], path, size=(7.0, 4.2)) -> None:
    """Plot every term (weighted values as recorded) and the objective on a log scale; PNG, atomically."""
    atomic_write_bytes(path, history_png(records, size))


def history_png(records: list[dict], size=(7.0, 4.2)) -> bytes:
    """The PNG of :func:`write_history_plot`."""
    # the Agg canvas of this figure alone: no pyplot, no process-wide backend switch (it may run on a second thread)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    x, series, boundaries = history_series(records)
    fig = Figure(figsize=size, dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for name, values in series.items():
        positive = [v if v > 0 else float("nan") for v in values]
        if all(v != v for v in positive):
            continue
        ax.plot(x, positive, label=name, lw=2.2 if name == "objective" else 1.2,
                color="black" if name == "objective" else None)
    for b in boundaries:
        ax.axvline(b, color="0.6", ls="--", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("iteration (all stages)")
    ax.set_ylabel("value")
    ax.set_title("objective terms")
    ax.grid(True, which="major", alpha=0.3)
    if series:
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def _img(out_dir: Path, name: str | None, alt: str) -> str:
    if not name:
        return ""
    p = out_dir / name
    if not p.is_file():
        return ""
    data = base64.b64encode(p.read_bytes()).decode("ascii")
    mime = "image/gif" if p.suffix == ".gif" else "image/png"
    return (f'<figure><img alt="{html.escape(alt)}" src="data:{mime};base64,{data}">'
            f"<figcaption>{html.escape(alt)}</figcaption></figure>")


def _fmt(v) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}"
    return html.escape(str(v))


# result.json entries written by ctubes.runs.features, shown as tables of their scalar values
FEATURE_KEYS = ("folding", "network", "smooth", "cone_net", "second_directrix")


#: Largest tube (vertices times 3) whose interactive 3D view is embedded in the report (~25 bytes a coordinate).
VIEW_MAX_COORDINATES = 300_000


def view_iframe(tubes, extra_meshes=None, title: str = "C-tube") -> str:
    """An interactive 3D view (the standalone snapshot) as a sandboxed ``<iframe srcdoc>``, or "" if too large."""
    from ctubes.viz.snapshot import snapshot_iframe

    group = list(tubes) if isinstance(tubes, list | tuple) else [tubes]
    if sum(int(np.asarray(t.vertices).size) for t in group) > VIEW_MAX_COORDINATES:
        return ""
    return snapshot_iframe(group if len(group) > 1 else group[0], 'class="view" title="3D view"', title=title,
                           extra_meshes=extra_meshes)


def report_html(result: dict, out_dir, view: str = "") -> str:
    """The report page of a run (a string); pictures are read from ``out_dir``.

    ``view`` is an interactive 3D view to embed (:func:`view_iframe`), shown first.
    """
    out_dir = Path(out_dir)
    files = result.get("files", {})
    title = result.get("title") or result.get("design", "")
    metric_keys = ["status", "objective", "closure_error", "defect_angle_deg", "max_quad_nonplanarity",
                   "min_gluing_edge_length", "self_intersections", "strips", "segments", "sheets", "M", "N"]
    if result.get("kind") == "network":  # no closure for tubes between connectors: the joints instead
        metric_keys = ["status", "objective", "tubes", "connectors", "initial_max_mismatch_mm", "max_mismatch_mm",
                       "connector_displacement_mm"] + metric_keys[4:]
    metrics = "".join(f"<tr><th>{k}</th><td>{_fmt(result.get(k))}</td></tr>" for k in metric_keys)
    stage_rows = "".join(
        f"<tr><td>{html.escape(s['name'])}</td><td>{html.escape(', '.join(s.get('variables', [])))}</td>"
        f"<td>{html.escape(', '.join(f'{k}={_fmt(v)}' for k, v in s['terms'].items()))}</td>"
        f"<td>{s['iterations']}</td><td>{s['evaluations']}</td><td>{s['time_s']:.2f}</td>"
        f"<td>{html.escape(s['status'])}</td></tr>" for s in result.get("stages", []))
    links = "".join(f'<li><a href="{html.escape(str(v))}">{html.escape(str(v))}</a> ({html.escape(k)})</li>'
                    for k, v in files.items())
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in result.get("notes", []))
    pictures = "".join([
        _img(out_dir, files.get("render_initial"), "initial tube"),
        _img(out_dir, files.get("render"), "result: one colour per strip"),
        _img(out_dir, files.get("history"), "objective terms over iterations (log scale)"),
        # a network run lists its fabrication files as fabrication_<kind>
        _img(out_dir, files.get("png") or files.get("fabrication_png"), "flat strips"),
        _img(out_dir, files.get("assembly") or files.get("fabrication_assembly"),
             "assembly: each part's id where it goes on the tube"),
        _img(out_dir, files.get("folding_gif"), "rigid folding motion (first lobe)"),
    ])
    message = f"<p>{html.escape(result['message'])}</p>" if result.get("message") else ""
    features = "".join(
        f"<h3>{html.escape(key)}</h3><table>" + "".join(
            f"<tr><th>{html.escape(k)}</th><td>{_fmt(v)}</td></tr>" for k, v in result[key].items()
            if not isinstance(v, list | dict)) + "</table>"
        for key in FEATURE_KEYS if isinstance(result.get(key), dict))
    features = f"<h2>Features</h2>{features}" if features else ""
    fig = f" &middot; Fig. {html.escape(result['figure'])}" if result.get("figure") else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>ctubes: {html.escape(result.get("design", ""))}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }}
figure {{ display: inline-block; margin: 0.5em; vertical-align: top; }}
img {{ max-width: 520px; border: 1px solid #ddd; }}
table {{ border-collapse: collapse; margin: 1em 0; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; font-size: 0.9em; }}
figcaption {{ font-size: 0.85em; color: #555; }}
iframe.view {{ width: 100%; height: 520px; border: 1px solid #ddd; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
<p><code>{html.escape(result.get("design", ""))}</code>{fig}</p>
{message}
{"<h2>3D view</h2>" + view if view else ""}
<div>{pictures}</div>
<h2>Metrics</h2><table>{metrics}</table>
{features}
<h2>Stages</h2>
<table><tr><th>stage</th><th>variables</th><th>final terms</th><th>iterations</th><th>evaluations</th>
<th>time (s)</th><th>status</th></tr>{stage_rows}</table>
<h2>Files</h2><ul>{links}</ul>
{"<h2>Notes</h2><ul>" + notes + "</ul>" if notes else ""}
</body></html>
"""


def write_report(result: dict, path, view: str = "") -> None:
    """Write ``report.html`` atomically beside the run's other files (``view``: see :func:`report_html`)."""
    path = Path(path)
    atomic_write_text(path, report_html(result, path.parent, view=view))
