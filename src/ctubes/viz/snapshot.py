"""Self-contained HTML snapshots of a tube: one file, no server, no network, no WebGL.

The page embeds the gluing curves as JSON and draws the strips' quads on a 2D
canvas with the painter's algorithm and two-sided Lambert shading, one colour
per strip; drag to orbit, wheel to zoom. It is meant for the gallery and the
README, where a viser server is not available.
"""

from __future__ import annotations

import html
import json

import numpy as np

from ctubes.core.faces import edge_faces, edges_of
from ctubes.errors import InvalidInputError
from ctubes.io.atomic import atomic_write_text
from ctubes.viz.palette import PALETTE

__all__ = ["notebook_html", "snapshot_html", "snapshot_iframe", "write_html"]

_VIEWER_JS = r"""
(function () {
  const data = JSON.parse(document.getElementById('ctubes-data').textContent);
  const canvas = document.getElementById('ctubes-canvas');
  const ctx = canvas.getContext('2d');
  const V = data.vertices, Q = data.quads;
  const quads = [];  // [a, b, c, d, colour]: vertex indices (a triangle repeats c) and a palette index, -1 grey
  for (let k = 0; k < Q.length; k += 5) quads.push(Q.slice(k, k + 5));
  let cx = 0, cy = 0, cz = 0;
  for (let k = 0; k < V.length; k += 3) { cx += V[k]; cy += V[k + 1]; cz += V[k + 2]; }
  const nv = V.length / 3; cx /= nv; cy /= nv; cz /= nv;
  let radius = 0;
  for (let k = 0; k < V.length; k += 3) {
    radius = Math.max(radius, Math.hypot(V[k] - cx, V[k + 1] - cy, V[k + 2] - cz));
  }
  let az = 0.6, el = 0.45, zoom = 1.0;
  const light = [0.3, 0.5, 0.81];
  function draw() {
    const W = canvas.width, H = canvas.height;
    ctx.fillStyle = data.background; ctx.fillRect(0, 0, W, H);
    const ca = Math.cos(az), sa = Math.sin(az), ce = Math.cos(el), se = Math.sin(el);
    const sc = zoom * 0.45 * Math.min(W, H) / radius;
    const P = new Float64Array(V.length);
    for (let k = 0; k < V.length; k += 3) {
      const x = V[k] - cx, y = V[k + 1] - cy, z = V[k + 2] - cz;
      const xr = ca * x + sa * y, yr = -sa * x + ca * y;
      P[k] = xr; P[k + 1] = ce * z - se * yr; P[k + 2] = se * z + ce * yr;
    }
    const order = quads.map((q, n) => [P[3 * q[0] + 2] + P[3 * q[1] + 2] + P[3 * q[2] + 2] + P[3 * q[3] + 2], n]);
    order.sort((a, b) => a[0] - b[0]);
    for (const [, n] of order) {
      const q = quads[n];
      const a = 3 * q[0], b = 3 * q[1], c = 3 * q[2], d = 3 * q[3];
      const ux = P[c] - P[a], uy = P[c + 1] - P[a + 1], uz = P[c + 2] - P[a + 2];
      const vx = P[d] - P[b], vy = P[d + 1] - P[b + 1], vz = P[d + 2] - P[b + 2];
      let nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      const len = Math.hypot(nx, ny, nz) || 1;
      const lam = 0.35 + 0.65 * Math.abs((nx * light[0] + ny * light[1] + nz * light[2]) / len);
      const col = q[4] < 0 ? [175, 175, 175] : data.palette[q[4] % data.palette.length];
      ctx.fillStyle = 'rgb(' + Math.round(col[0] * lam) + ',' + Math.round(col[1] * lam) + ',' +
        Math.round(col[2] * lam) + ')';
      ctx.strokeStyle = ctx.fillStyle;
      ctx.beginPath();
      for (const k of [a, b, c, d]) {
        const px = W / 2 + sc * P[k], py = H / 2 - sc * P[k + 1];
        if (k === a) ctx.moveTo(px, py); else ctx.lineTo(px, py);
      }
      ctx.closePath(); ctx.fill(); ctx.stroke();
    }
    canvas.dataset.drawn = String(Number(canvas.dataset.drawn || 0) + 1);
  }
  function resize() {
    // Size the drawing buffer to the laid-out canvas; a notebook's iframe may have no size yet (1 x 1 px) when
    // this first runs, so the ResizeObserver below sizes it again on first layout and on every later change.
    const r = canvas.getBoundingClientRect();
    const w = Math.max(1, Math.round(r.width)), h = Math.max(1, Math.round(r.height));
    if (w === canvas.width && h === canvas.height && canvas.dataset.drawn) return;
    canvas.width = w; canvas.height = h;
    draw();
  }
  let dragging = null;
  canvas.addEventListener('pointerdown', (e) => {
    dragging = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener('pointerup', () => { dragging = null; });
  canvas.addEventListener('pointermove', (e) => {
    if (!dragging) return;
    az -= 0.01 * (e.clientX - dragging[0]);
    el = Math.max(-1.55, Math.min(1.55, el + 0.01 * (e.clientY - dragging[1])));
    dragging = [e.clientX, e.clientY]; draw();
  });
  canvas.addEventListener('wheel', (e) => { e.preventDefault(); zoom *= Math.exp(-0.001 * e.deltaY); draw(); },
    { passive: false });
  window.addEventListener('resize', resize);
  if (window.ResizeObserver) new ResizeObserver(() => resize()).observe(canvas);
  resize();
  requestAnimationFrame(resize);
})();
"""

_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>
html, body {{ margin: 0; height: 100%; font-family: system-ui, sans-serif; background: {background}; }}
#ctubes-canvas {{ width: 100%; height: calc(100% - 2.2em); display: block; touch-action: none; cursor: grab; }}
#ctubes-caption {{ height: 2.2em; line-height: 2.2em; padding: 0 0.8em; font-size: 13px; color: #444; }}
</style>
</head>
<body>
<canvas id="ctubes-canvas"></canvas>
<div id="ctubes-caption">{caption}</div>
<script type="application/json" id="ctubes-data">{data}</script>
<script>{script}</script>
</body>
</html>
"""


def _tube_quads(M: int, N: int, edges: np.ndarray, offset: int, colour: int) -> np.ndarray:
    """``(S (M - 1), 5)`` rows ``a, b, c, d, colour`` of every strip quad, vertices numbered from ``offset``."""
    faces, strip_of = edge_faces(M, N, edges)
    return np.concatenate([faces + offset, (colour + strip_of)[:, None]], axis=-1)


def snapshot_html(tube, title: str = "C-tube", caption: str | None = None, background: str = "#ffffff",
                  digits: int = 6, extra_meshes=None) -> str:
    """The HTML text of a snapshot of ``tube`` (see :func:`write_html`).

    ``tube`` may also be a list of tubes (a network, each tube's strips in the palette's colours
    in turn) and ``extra_meshes`` a list of ``(points (P, 3), triangles (T, 3))`` drawn in grey
    (connectors).
    """
    tubes = list(tube) if isinstance(tube, list | tuple) else [tube]
    if not tubes:
        raise InvalidInputError("tube: expected a tube or a non-empty list of tubes, received an empty list")
    points, quads, offset, colour, strips = [], [], 0, 0, 0
    for t in tubes:
        V = np.asarray(t.vertices, dtype=float)
        if V.ndim != 3 or V.shape[2] != 3 or V.shape[0] < 2 or V.shape[1] < 2:
            raise InvalidInputError(f"tube.vertices: expected shape (M, N, 3) with M, N >= 2, received {V.shape}")
        edges = edges_of(t)
        quads.append(_tube_quads(V.shape[0], V.shape[1], edges, offset, colour))
        points.append(V.reshape(-1, 3))
        offset += V.shape[0] * V.shape[1]
        colour += len(edges)
        strips += len(edges)
    for P, T in extra_meshes or ():
        P, T = np.asarray(P, dtype=float).reshape(-1, 3), np.asarray(T, dtype=int).reshape(-1, 3)
        quads.append(np.c_[T + offset, T[:, 2:] + offset, np.full(len(T), -1)])
        points.append(P)
        offset += len(P)
    first = tubes[0]
    M, N = first.vertices.shape[:2]
    if caption is None:
        size = f"M = {M}, N = {N}" if len(tubes) == 1 else f"{len(tubes)} tubes"
        caption = f"{html.escape(title)}: {size}, {strips} developable strips. Drag to orbit, wheel to zoom."
    payload = {
        "vertices": [float(f"{v:.{digits}g}") for v in np.concatenate(points).reshape(-1)],
        "quads": np.concatenate(quads).astype(int).reshape(-1).tolist(),
        "palette": PALETTE.tolist(),
        "background": background,
    }
    if len(tubes) == 1:  # what one tube is, for readers of the page's data
        payload.update({"M": int(M), "N": int(N), "edges": edges_of(first).tolist(),
                        "closed_generatrix": bool(getattr(first, "closed_generatrix", False)),
                        "directrix": [float(f"{v:.{digits}g}")
                                      for v in np.asarray(first.directrix, dtype=float).reshape(-1)]})
    data = json.dumps(payload, separators=(",", ":")).replace("</", "<\\/")
    return _PAGE.format(title=html.escape(title), caption=caption, data=data, script=_VIEWER_JS,
                        background=background)


def snapshot_iframe(tube, attributes: str = "", title: str = "C-tube", extra_meshes=None) -> str:
    """The snapshot as a sandboxed ``<iframe srcdoc>`` (scripts only) to embed in another page or a notebook.

    ``attributes`` are added to the iframe tag (size, class, style).
    """
    page = snapshot_html(tube, title=title, extra_meshes=extra_meshes)
    return f'<iframe srcdoc="{html.escape(page, quote=True)}" {attributes} sandbox="allow-scripts"></iframe>'


def write_html(tube, path, title: str = "C-tube", caption: str | None = None, background: str = "#ffffff",
               extra_meshes=None) -> None:
    """Write a self-contained HTML page that shows ``tube`` in 3D without a server.

    Parameters
    ----------
    tube : ctubes.Tube, ctubes.variants.line_network.NetworkTube or list of them
        Anything with ``vertices (M, N, 3)``, ``directrix (M, 3)`` and ``closed_generatrix``, or a
        line network's ``edges`` (one strip per graph edge); a list draws every tube (a network).
    path : str or Path
    title, caption : str
        Page title and the line under the view (default: size and strip count).
    background : str
        CSS colour.
    extra_meshes : list of ((P, 3) float array, (T, 3) int array), optional
        Triangle meshes drawn in grey beside the strips (a network's connectors).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from ctubes.explorer.design import example_design
    >>> from ctubes.explorer.pipeline import build
    >>> tube = build(example_design("trefoil", M=60)).tube
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "trefoil.html"
    >>> write_html(tube, out, title="trefoil")
    >>> "ctubes-canvas" in out.read_text() and "http" not in out.read_text().split("<script>")[1]
    True
    """
    atomic_write_text(path, snapshot_html(tube, title=title, caption=caption, background=background,
                                          extra_meshes=extra_meshes))


def notebook_html(shape) -> str:
    """What Jupyter shows for a tube (``_repr_html_``): the standalone snapshot in a sandboxed iframe.

    Drag to orbit, wheel to zoom; no server, no WebGL, nothing fetched.
    """
    return snapshot_iframe(shape, 'width="100%" height="460" style="border: 1px solid #ddd"',
                           title=type(shape).__name__)
