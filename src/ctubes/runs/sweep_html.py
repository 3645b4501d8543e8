"""``sweep.html``: a sortable table of a sweep's rows, a contact sheet of the renders, scatter plots.

The table sorts by any column on a click (a few lines of script, no library). Renders are linked
by relative path (``runs/<id>/render.png``), so the page is read from the sweep folder; the
scatter plots (each chosen metric against each swept key) are embedded as a PNG.
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path

from ctubes.io.atomic import atomic_write_text
from ctubes.runs.sweep_exec import COLUMNS, row_ok

__all__ = ["DEFAULT_METRICS", "scatter_png", "sweep_html", "write_sweep_html"]

DEFAULT_METRICS = ("objective", "closure_error", "defect_angle_deg", "time_s")

_SORT_JS = """
document.querySelectorAll("table.sweep th").forEach((th, col) => th.addEventListener("click", () => {
  const body = th.closest("table").tBodies[0], up = th.dataset.dir !== "up";
  th.closest("tr").querySelectorAll("th").forEach(h => delete h.dataset.dir);
  th.dataset.dir = up ? "up" : "down";
  const key = tr => { const c = tr.cells[col], v = c.dataset.v ?? c.textContent;
                      const n = parseFloat(v); return isNaN(n) ? v : n; };
  [...body.rows].sort((a, b) => { const x = key(a), y = key(b);
    const r = (typeof x === typeof y) ? (x < y ? -1 : x > y ? 1 : 0) : (typeof x === "number" ? -1 : 1);
    return up ? r : -r; }).forEach(tr => body.appendChild(tr));
}));
"""


def _fmt(v) -> str:
    if v is None or v == "":
        return ""
    if isinstance(v, float):
        return f"{v:.6g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}"
    return str(v)


def _number(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def scatter_png(rows, keys, metrics) -> bytes | None:
    """One scatter plot per (metric, swept key): failed designs are left out. None when nothing to plot."""
    metrics = [m for m in metrics if any(_number(r.get(m)) is not None for r in rows)]
    if not rows or not keys or not metrics:
        return None
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(3.2 * len(keys), 2.6 * len(metrics)), dpi=100)
    for i, m in enumerate(metrics):
        for j, k in enumerate(keys):
            ax = fig.add_subplot(len(metrics), len(keys), i * len(keys) + j + 1)
            ok = [r for r in rows if row_ok(r) and _number(r.get(m)) is not None]
            xs = [r.get(k) for r in ok]
            if xs and all(_number(x) is not None for x in xs):
                ax.scatter(xs, [r[m] for r in ok], s=14)
            else:  # a categorical key (e.g. a curve name): one column per value
                cats = sorted({str(x) for x in xs})
                ax.scatter([cats.index(str(x)) for x in xs], [r[m] for r in ok], s=14)
                ax.set_xticks(range(len(cats)), cats, fontsize=7)
            ax.set_xlabel(k, fontsize=8)
            ax.set_ylabel(m, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def _contact_sheet(rows, keys, out_dir: Path) -> str:
    cards = []
    for r in rows:
        caption = ", ".join(f"{k.rsplit('.', 1)[-1]}={_fmt(r.get(k))}" for k in keys)
        render = f"{r.get('run', '')}/render.png"
        img = (f'<a href="{html.escape(r.get("run", ""))}/report.html"><img loading="lazy" '
               f'alt="{html.escape(caption)}" src="{html.escape(render)}"></a>' if (out_dir / render).is_file()
               else '<div class="none">no render</div>')
        status = "" if row_ok(r) else f' <b class="bad">{html.escape(str(r.get("status")))}</b>'
        cards.append(f"<figure>{img}<figcaption>{html.escape(caption)}{status}</figcaption></figure>")
    return "".join(cards)


def sweep_html(result, out_dir, metrics=None) -> str:
    """The page of a :class:`ctubes.runs.sweep.SweepResult` (a string); renders are looked up in ``out_dir``."""
    out_dir = Path(out_dir)
    rows, keys = result.rows, list(result.keys)
    columns = [*keys, *(c for c in COLUMNS if c != "id")]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = []
    for r in rows:
        cells = []
        for c in columns:
            v = r.get(c)
            if c == "run":
                cells.append(f'<td><a href="{html.escape(str(v))}/report.html">{html.escape(str(v))}</a></td>')
            elif c == "error":
                short = str(v or "").splitlines()[0][:120] if v else ""
                cells.append(f'<td title="{html.escape(str(v or ""))}">{html.escape(short)}</td>')
            else:
                num = _number(v)
                data = f' data-v="{num!r}"' if num is not None else ""
                cells.append(f"<td{data}>{html.escape(_fmt(v))}</td>")
        cls = "" if row_ok(r) else ' class="bad"'
        body.append(f"<tr{cls}>{''.join(cells)}</tr>")
    png = scatter_png(rows, keys, list(metrics or DEFAULT_METRICS))
    plots = (f'<h2>Metrics against the swept values</h2><img class="plots" alt="scatter plots" '
             f'src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}">' if png else "")
    b = result.bisection
    bis = ""
    if b:
        bis = (f"<h2>Bisection</h2><p>{html.escape(b['metric'])} = {b['value']:g} at <b>{html.escape(b['key'])} = "
               f"{_fmt(b['found'])}</b> (bracket {_fmt(b['bracket'][0])} to {_fmt(b['bracket'][1])}, "
               f"{b['runs']} runs{'' if b['converged'] else ', not converged'}) {html.escape(b['message'])}</p>")
    n_bad = sum(not row_ok(r) for r in rows)
    title = f"ctubes sweep: {out_dir.name}"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em; color: #222; }}
table.sweep {{ border-collapse: collapse; font-size: 0.85em; }}
table.sweep th {{ cursor: pointer; background: #f3f3f3; position: sticky; top: 0; }}
table.sweep th[data-dir=up]::after {{ content: " \\25B2"; }}
table.sweep th[data-dir=down]::after {{ content: " \\25BC"; }}
th, td {{ border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: left; white-space: nowrap; }}
tr.bad td, .bad {{ color: #a00; }}
figure {{ display: inline-block; margin: 0.4em; width: 220px; vertical-align: top; }}
figure img {{ width: 220px; border: 1px solid #ddd; }} figcaption {{ font-size: 0.8em; color: #555; }}
.none {{ width: 220px; height: 160px; background: #eee; color: #888; display: flex; align-items: center;
         justify-content: center; }}
img.plots {{ max-width: 100%; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
<p>{len(rows)} designs, {n_bad} not usable (exit code not 0); swept: {html.escape(", ".join(keys))};
{result.wall_s:.1f} s on
{html.escape(result.backend)}{" (interrupted: run again with --resume)" if result.interrupted else ""}.
Data: <a href="sweep.csv">sweep.csv</a>, <a href="sweep.json">sweep.json</a>. Click a column to sort.</p>
{bis}
<h2>Designs</h2>
<table class="sweep"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>
<h2>Contact sheet</h2><div>{_contact_sheet(rows, keys, out_dir)}</div>
{plots}
<script>{_SORT_JS}</script>
</body></html>
"""


def write_sweep_html(result, path, metrics=None) -> None:
    """Write ``sweep.html`` atomically (see :func:`sweep_html`)."""
    path = Path(path)
    atomic_write_text(path, sweep_html(result, path.parent, metrics=metrics))
