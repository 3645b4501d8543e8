"""Explorer latency, page side: an input in a real browser -> the new tube drawn in the page.

Starts the explorer on the trefoil lamp, opens it in Debian's headless Chromium (playwright with
``executable_path``), and for each configuration drags the rotation slider's thumb with the mouse in 12
moves 60 ms apart and a control point's handle in 20 moves 50 ms apart. Each input is timed up to the
frame after the page uploaded the new strip vertex buffers to WebGL (:mod:`ctubes.explorer.probe`),
and split into legs. An input is matched causally: with the first update whose input reached the server after
it, that update's message batch in the page, and the first strip upload after that batch (the first upload
after the input may carry an earlier input's update when the page's frames are slower than the inputs):

- server: input -> the server has built the tube and flushed the mesh messages;
- to page: -> the batch reaches the page's main thread (waits while the main thread is busy drawing);
- drawn: -> the page has applied the update and handed on the frame holding it (viser applies scene
  messages at the start of a frame and the new geometry is drawn in the frame after).

"frame" is the median interval between animation frames while dragging: what one redraw of the scene
costs in this browser. Headless Chromium has no GPU here: "software" composites the page on the CPU
(``--disable-gpu``, the main thread waits for each WebGL frame to be read back), "gpu-swiftshader"
composites with SwiftShader's Vulkan (``--enable-unsafe-swiftshader --use-angle=swiftshader``), which is
closer to a browser with a GPU. Both rasterize WebGL in software on this machine's 2 cores.

The tests' launch (``tests/test_explorer_browser.py``) is "software": the plain headless Chromium here.
``--trace`` also records a Chrome trace of the page's main thread during the control-point drag and prints how
much of it waited for WebGL frames to be read back (the drag's numbers then include the tracing's own cost).

Run: ``python benchmarks/bench_explorer_page.py [--sizes 199,2000] [--viewports 960x640,480x320]
[--compositors software,gpu-swiftshader] [--trace]``. Issue 13's target is the page leg without the draw (input -> new
vertex buffer uploaded): median <= 40 ms at M = 199 and <= 80 ms at M = 2000; the draw is reported as
information (it is the browser's GPU's cost, and there is no GPU here).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHROMIUM = "/usr/bin/chromium"
BASE_ARGS = ["--headless", "--no-sandbox", "--disable-quic", "--no-first-run", "--disable-background-networking",
             "--disable-component-update", "--disable-sync"]
#: Issue 13's page-leg targets (input -> new vertex buffer uploaded to WebGL, median), ms, by M.
TARGET_MS = {199: 40.0, 2000: 80.0}
COMPOSITORS = {
    "software": ["--disable-gpu"],
    "gpu-swiftshader": ["--enable-unsafe-swiftshader", "--use-angle=swiftshader"],
}


class MainThreadTrace:
    """A Chrome trace of the page's renderer main thread (CDP ``Tracing``) while a block runs.

    :meth:`readback` is what the software compositor costs that thread: the time its tasks spend in
    ``GLES2::ReadPixels``, waiting for the GPU process (SwiftShader) to finish rasterizing each WebGL frame
    so it can be copied back for compositing on the CPU.
    """

    CATEGORIES = "toplevel,gpu,cc"

    def __init__(self, ctx, page):
        self.cdp = ctx.new_cdp_session(page)
        self.events, self.done = [], []
        self.cdp.on("Tracing.dataCollected", lambda e: self.events.extend(e["value"]))
        self.cdp.on("Tracing.tracingComplete", lambda e: self.done.append(True))

    def __enter__(self):
        self.cdp.send("Tracing.start", {"categories": self.CATEGORIES, "transferMode": "ReportEvents"})
        return self

    def __exit__(self, *exc):
        self.cdp.send("Tracing.end")
        deadline = time.time() + 30
        while not self.done and time.time() < deadline:
            time.sleep(0.05)

    def readback(self) -> dict:
        """``{"tasks_ms", "readback_ms", "frames", "frame_readback_ms"}`` of the renderer main thread."""
        main = {(e["pid"], e["tid"]) for e in self.events
                if e.get("ph") == "M" and e.get("args", {}).get("name") == "CrRendererMain"}

        def durations(name):
            return [e["dur"] / 1e3 for e in self.events
                    if e.get("ph") == "X" and e.get("name") == name and (e["pid"], e["tid"]) in main]

        tasks, reads = durations("ThreadControllerImpl::RunTask"), durations("GLES2::ReadPixels")
        return {"tasks_ms": sum(tasks), "readback_ms": sum(reads), "frames": len(reads),
                "frame_readback_ms": float(np.median(reads)) if reads else float("nan")}


def measure(sync_api, M: int, viewport: tuple[int, int], compositor: str, trace: bool = False) -> dict:
    from ctubes.explorer import probe, start

    server = start("trefoil-lamp", out_dir=tempfile.mkdtemp(prefix="ctubes-bench-"), warm_up=False)
    profile = tempfile.mkdtemp(prefix="ctubes-chromium-")
    try:
        if server.state.page.M != M:
            server.state.apply(M=M)
        with sync_api.sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, args=BASE_ARGS + COMPOSITORS[compositor], headless=True,
                viewport={"width": viewport[0], "height": viewport[1]})
            ctx.add_init_script(probe.PAGE_PROBE)
            page = ctx.new_page()
            page.goto(server.url)
            page.wait_for_selector(".ctubes-revision", timeout=60_000)
            page.wait_for_timeout(2500)
            page.evaluate(probe.RESET)
            thumb = page.locator("[role=slider][aria-valuemin='-180']").first
            revision = server.state.revision
            probe.drag_slider(page, thumb, steps=12)
            page.wait_for_timeout(1000)
            if server.state.revision <= revision:
                raise RuntimeError("the rotation slider did not move (is the panel open?)")
            slider = probe.summary(probe.latencies(page.evaluate(probe.READ), M, *probe.server_times(server.timings)))
            page.evaluate(probe.RESET)
            page.evaluate("() => window.__ctubesProbe.startFrames()")
            k = probe.visible_control_point(page, server)
            with MainThreadTrace(ctx, page) if trace else contextlib.nullcontext() as traced:
                moved = probe.drag_control_point(page, server, k, steps=20)
            record = page.evaluate(probe.READ)
            if not moved.any():  # the handle was under the control panel (small viewports)
                record["inputs"] = []
            drag = probe.summary(probe.latencies(record, M, *probe.server_times(server.timings)))
            ctx.close()
        legs = [1e3 * t.server_s for t in list(server.timings) if t.server_s is not None]
        return {"slider": slider, "drag": drag, "frame": probe.frame_interval(record),
                "server": float(np.median(legs)) if legs else float("nan"),
                "main_thread": traced.readback() if trace else None}
    finally:
        server.stop()
        shutil.rmtree(profile, ignore_errors=True)


def _ms(v: float) -> str:
    return "–" if v != v else f"{v:.0f}"  # NaN: nothing measured


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="199,2000")
    parser.add_argument("--viewports", default="960x640,480x320")
    parser.add_argument("--compositors", default="software,gpu-swiftshader")
    parser.add_argument("--trace", action="store_true",
                        help="also trace the page's main thread during the control-point drag: its time waiting for "
                             "each WebGL frame's readback (GLES2::ReadPixels)")
    args = parser.parse_args(argv)
    if not Path(CHROMIUM).exists():
        print(f"headless Chromium not found at {CHROMIUM} (apt-get install chromium)", file=sys.stderr)
        return 2
    from playwright import sync_api

    sizes = [int(v) for v in args.sizes.split(",")]
    viewports = [tuple(int(x) for x in v.split("x")) for v in args.viewports.split(",")]
    compositors = args.compositors.split(",")
    for c in compositors:
        if c not in COMPOSITORS:
            parser.error(f"--compositors: expected names from {sorted(COMPOSITORS)}, received {c!r}")
    load = os.getloadavg()
    print(f"page leg: input event -> new strip vertex buffer uploaded to WebGL, ms (median / p90); then the draw: "
          f"-> the frame after the upload (total), and one frame's interval; server leg: input received -> mesh "
          f"sent (median). Load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores\n")
    print("| M | viewport | compositor | page leg, slider | page leg, drag | target | met | drawn, slider "
          "| drawn, drag | frame | server leg |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    traces = []
    for M in sizes:
        for vw, vh in viewports:
            for c in compositors:
                r = measure(sync_api, M, (vw, vh), c, trace=args.trace)
                s, d = r["slider"], r["drag"]
                target = TARGET_MS.get(M)
                legs = [v for v in (s["upload"], d["upload"]) if v == v]
                met = "–" if target is None or not legs else ("yes" if max(legs) <= target else "no")
                print(f"| {M} | {vw}×{vh} | {c} | {_ms(s['upload'])} / {_ms(s['upload_p90'])} "
                      f"| {_ms(d['upload'])} / {_ms(d['upload_p90'])} | {'–' if target is None else f'<= {target:g}'} "
                      f"| {met} | {_ms(s['median'])} | {_ms(d['median'])} | {_ms(r['frame'])} "
                      f"| {_ms(r['server'])} |", flush=True)
                if r["main_thread"] is not None:
                    traces.append((M, vw, vh, c, r["main_thread"]))
    for M, vw, vh, c, t in traces:
        share = t["readback_ms"] / t["tasks_ms"] if t["tasks_ms"] else float("nan")
        print(f"M = {M}, {vw}×{vh}, {c}: during the drag the page's main thread ran {t['tasks_ms']:.0f} ms of tasks, "
              f"{t['readback_ms']:.0f} ms ({share:.0%}) of them waiting in GLES2::ReadPixels for {t['frames']} WebGL "
              f"frames ({_ms(t['frame_readback_ms'])} ms each, median)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
