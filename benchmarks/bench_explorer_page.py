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

Run: ``python benchmarks/bench_explorer_page.py [--sizes 199,2000] [--viewports 960x640,480x320]
[--compositors software,gpu-swiftshader]``. Issue 13's target is the page leg without the draw (input -> new
vertex buffer uploaded): median <= 40 ms at M = 199 and <= 80 ms at M = 2000; the draw is reported as
information (it is the browser's GPU's cost, and there is no GPU here).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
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


def measure(sync_api, M: int, viewport: tuple[int, int], compositor: str) -> dict:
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
            moved = probe.drag_control_point(page, server, k, steps=20)
            record = page.evaluate(probe.READ)
            if not moved.any():  # the handle was under the control panel (small viewports)
                record["inputs"] = []
            drag = probe.summary(probe.latencies(record, M, *probe.server_times(server.timings)))
            ctx.close()
        legs = [1e3 * t.server_s for t in list(server.timings) if t.server_s is not None]
        return {"slider": slider, "drag": drag, "frame": probe.frame_interval(record),
                "server": float(np.median(legs)) if legs else float("nan")}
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
    for M in sizes:
        for vw, vh in viewports:
            for c in compositors:
                r = measure(sync_api, M, (vw, vh), c)
                s, d = r["slider"], r["drag"]
                target = TARGET_MS.get(M)
                legs = [v for v in (s["upload"], d["upload"]) if v == v]
                met = "–" if target is None or not legs else ("yes" if max(legs) <= target else "no")
                print(f"| {M} | {vw}×{vh} | {c} | {_ms(s['upload'])} / {_ms(s['upload_p90'])} "
                      f"| {_ms(d['upload'])} / {_ms(d['upload_p90'])} | {'–' if target is None else f'<= {target:g}'} "
                      f"| {met} | {_ms(s['median'])} | {_ms(d['median'])} | {_ms(r['frame'])} "
                      f"| {_ms(r['server'])} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
