"""Page-side latency probes for the explorer in a real browser (the browser tests and ``benchmarks/``).

What "the new tube is on screen" means here: the page uploads the new strip vertex buffer to WebGL
(``bufferData`` / ``bufferSubData`` of exactly one strip's ``(2M, 3)`` float32 buffer) inside a
frame, and the frame after that one has begun, so the frame holding the new tube has been handed to
the compositor. :data:`PAGE_PROBE` is an init script that timestamps, on the page's clock:

- every key press and every pointer move with a button held (the inputs);
- every message batch the page's main thread receives from viser's websocket worker;
- every vertex-buffer upload, with its size and the start of the next frame.

:func:`latencies` matches each input with the update it caused: the first update whose input reached the
server after it, that update's message batch in the page and the first strip-sized upload after the batch,
and splits the time into legs (the server's times, :func:`server_times`, are on the same wall clock as the
page's ``performance.timeOrigin``).

Nothing here imports a browser driver: the strings are evaluated by playwright in the tests.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

__all__ = [
    "drag_control_point", "drag_slider", "frame_interval", "latencies", "Latency", "PAGE_PROBE", "READ", "RESET",
    "screen_position", "server_times", "strip_bytes", "summary", "visible_control_point",
]

#: Init script (``BrowserContext.add_init_script``): must run before the page creates its WebGL context.
PAGE_PROBE = """
(() => {
  const probe = window.__ctubesProbe = {inputs: [], batches: [], uploads: [], frames: []};
  const mark = (e) => { if (e.type !== 'pointermove' || e.buttons) probe.inputs.push(performance.now()); };
  for (const type of ['keydown', 'pointermove']) document.addEventListener(type, mark, true);
  const Worker = window.Worker;
  function ProbedWorker(...args) {
    const w = new Worker(...args);
    w.addEventListener('message', () => probe.batches.push(performance.now()));
    return w;
  }
  ProbedWorker.prototype = Worker.prototype;
  window.Worker = ProbedWorker;
  for (const Context of [window.WebGLRenderingContext, window.WebGL2RenderingContext]) {
    if (!Context) continue;
    for (const name of ['bufferData', 'bufferSubData']) {
      const original = Context.prototype[name];
      Context.prototype[name] = function (target, a, b, ...rest) {
        const result = original.call(this, target, a, b, ...rest);
        const data = name === 'bufferData' ? a : b;  // bufferSubData(target, offset, data, ...)
        if (target === 0x8892 && data && data.byteLength) {  // ARRAY_BUFFER
          const upload = [performance.now(), data.byteLength, null];
          probe.uploads.push(upload);
          requestAnimationFrame(() => { upload[2] = performance.now(); });
        }
        return result;
      };
    }
  }
  const tick = (t) => { probe.frames.push(t); requestAnimationFrame(tick); };
  probe.startFrames = () => { probe.frames = []; requestAnimationFrame(tick); };
})();
"""

#: Evaluate to start a fresh record (keeps the hooks; clears what was recorded).
RESET = ("() => { const p = window.__ctubesProbe; p.inputs = []; p.batches = []; p.uploads = []; "
         "return performance.timeOrigin; }")
#: Evaluate to read the record: ``{timeOrigin, inputs, batches, uploads, frames}``.
READ = ("() => { const p = window.__ctubesProbe; return {timeOrigin: performance.timeOrigin, inputs: p.inputs, "
        "batches: p.batches, uploads: p.uploads, frames: p.frames}; }")


@dataclass(frozen=True)
class Latency:
    """One input's way to the screen, milliseconds.

    Attributes
    ----------
    total : float
        Input event -> the frame holding the new tube has been handed on.
    to_upload : float
        Input event -> the new strip vertex buffer uploaded to WebGL (the page leg without the draw, issue 13's
        target).
    to_server_sent : float or None
        Input -> the server has built the tube and flushed the mesh messages (browser -> server transfer,
        event handling, construction, mesh update). None without server send times.
    to_page : float or None
        Server flush -> the batch reaches the page's main thread (transfer, and the main thread being busy).
    to_screen : float or None
        That arrival -> the next frame after the upload (the page applying the update and drawing).
    """

    total: float
    to_upload: float
    to_server_sent: float | None
    to_page: float | None
    to_screen: float | None


def strip_bytes(M: int) -> int:
    """Size of one strip's vertex buffer in the page, bytes: ``(2M, 3)`` float32."""
    return 2 * int(M) * 3 * 4


def latencies(record: dict, M: int, sent_at=(), received_at=None) -> list[Latency]:
    """Each input's :class:`Latency`, from a :data:`READ` record.

    Parameters
    ----------
    record : dict
        What :data:`READ` returned.
    M : int
        Rungs of the tube on screen (picks the strip-sized uploads).
    sent_at : sequence of float
        Server flush times, seconds since the epoch (:attr:`UpdateTiming.sent_at`).
    received_at : sequence of float or None, optional
        When each of those updates' input reached the server, seconds since the epoch (``sent_at - server_s``;
        None for an update no input caused). Given, an input is matched causally: with the first update whose
        input reached the server after it, that update's message batch in the page, and the first strip upload
        after that batch. Without it, with the first strip upload after the input, which can carry an earlier
        input's update when inputs come faster than updates (a lower bound).

    Returns
    -------
    list of Latency
        One per input that a strip upload followed (inputs after the last upload are dropped).
    """
    origin = float(record["timeOrigin"])
    sent = sorted(1e3 * float(t) - origin for t in sent_at)
    batches = sorted(record["batches"])
    size = strip_bytes(M)
    uploads = sorted((t, drawn) for t, nbytes, drawn in record["uploads"] if nbytes == size and drawn is not None)
    caused = None if received_at is None else sorted(
        (1e3 * float(r) - origin, 1e3 * float(ts) - origin) for r, ts in zip(received_at, sent_at, strict=True)
        if r is not None)
    out = []
    for t in sorted(record["inputs"]):
        if caused is None:
            upload = next(((tu, drawn) for tu, drawn in uploads if tu >= t), None)
            s = None if upload is None else next((ts for ts in sent if t <= ts <= upload[0]), None)
            arrival = next((tb for tb in batches if s is not None and tb >= s), None)
        else:
            s = next((ts for tr, ts in caused if tr >= t), None)
            arrival = next((tb for tb in batches if s is not None and tb >= s), None)
            upload = next(((tu, drawn) for tu, drawn in uploads if arrival is not None and tu >= arrival), None)
        if upload is None:
            continue
        out.append(Latency(
            total=upload[1] - t,
            to_upload=upload[0] - t,
            to_server_sent=None if s is None else s - t,
            to_page=None if arrival is None else arrival - s,
            to_screen=None if arrival is None else upload[1] - arrival,
        ))
    return out


def server_times(timings) -> tuple[list[float], list[float | None]]:
    """``(sent_at, received_at)`` of the server's :class:`~ctubes.explorer.server.UpdateTiming` records, for
    :func:`latencies`: when each update was flushed, and when the input it applied reached the server."""
    timings = list(timings)
    return ([t.sent_at for t in timings],
            [None if t.server_s is None else t.sent_at - t.server_s for t in timings])


def summary(rows: list[Latency]) -> dict:
    """Medians of each leg and the 90th percentiles of the total and of the upload, milliseconds (NaN where unknown)."""
    def med(values):
        values = [v for v in values if v is not None]
        return float(np.median(values)) if values else float("nan")

    totals = [r.total for r in rows]
    return {
        "n": len(rows),
        "median": med(totals),
        "p90": float(np.percentile(totals, 90)) if totals else float("nan"),
        "upload": med(r.to_upload for r in rows),
        "upload_p90": float(np.percentile([r.to_upload for r in rows], 90)) if rows else float("nan"),
        "to_server_sent": med(r.to_server_sent for r in rows),
        "to_page": med(r.to_page for r in rows),
        "to_screen": med(r.to_screen for r in rows),
    }


def frame_interval(record: dict) -> float:
    """Median time between consecutive animation frames recorded after ``startFrames()``, ms."""
    frames = np.asarray(record["frames"], dtype=float)
    return float(np.median(np.diff(frames))) if len(frames) > 2 else float("nan")


# -- driving the page (playwright ``Page`` objects are passed in; nothing is imported here) -------------

def screen_position(server, box: dict, point) -> tuple[float, float]:
    """Pixel position of a world point in the page's canvas, from the first client's camera.

    Parameters
    ----------
    server : ctubes.explorer.server.ExplorerServer
    box : dict
        The canvas' bounding box (``x``, ``y``, ``width``, ``height``), page pixels.
    point : (3,) float array
    """
    import viser.transforms as tf

    client = next(iter(server.server.get_clients().values()))
    cam = client.camera
    R = tf.SO3(np.asarray(cam.wxyz)).as_matrix()
    pc = R.T @ (np.asarray(point, dtype=float) - cam.position)  # camera frame, OpenCV convention
    f = (box["height"] / 2) / np.tan(cam.fov / 2)
    return box["x"] + box["width"] / 2 + f * pc[0] / pc[2], box["y"] + box["height"] / 2 + f * pc[1] / pc[2]


def visible_control_point(page, server) -> int:
    """The control point drawn farthest left in the view (clear of the control panel on the right)."""
    box = page.locator("canvas").first.bounding_box()
    xs = [screen_position(server, box, q)[0] for q in server.state.page.control_points]
    return int(np.argmin(xs))


def drag_control_point(page, server, k: int, steps: int = 10, pixels: float = 5.0,
                       pause_ms: float = 50.0) -> np.ndarray:
    """Drag the z arrow of control point ``k``'s handle upwards in ``steps`` moves; the point's displacement."""
    q = server.state.page.control_points[k].copy()
    box = page.locator("canvas").first.bounding_box()
    x, y = screen_position(server, box, q + [0.0, 0.0, 0.7 * 0.05 * server.scene.size])  # on the z arrow's shaft
    page.mouse.move(x, y)
    page.mouse.down()
    for i in range(1, steps + 1):
        page.mouse.move(x, y - pixels * i)
        page.wait_for_timeout(pause_ms)
    page.mouse.up()
    deadline = time.time() + 30
    while server.state._drag_start is not None or server.drag.dragging is not None:
        if time.time() > deadline:
            raise TimeoutError("the drag did not end within 30 s")
        time.sleep(0.05)
    return server.state.page.control_points[k] - q


def drag_slider(page, thumb, steps: int = 10, pixels: float = 4.0, pause_ms: float = 60.0) -> None:
    """Drag a slider's thumb (a playwright locator) to the right in ``steps`` moves, as a user does.

    The mouse, not the arrow keys: viser's camera also orbits on arrow keys pressed on a focused
    slider thumb (it only ignores keys typed into form fields), which would redraw the scene twice.
    """
    thumb.scroll_into_view_if_needed()
    box = thumb.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    for i in range(1, steps + 1):
        page.mouse.move(x + pixels * i, y)
        page.wait_for_timeout(pause_ms)
    page.mouse.up()
