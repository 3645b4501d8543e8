"""Explorer latency, server side: a change -> new tube built -> mesh update on the wire.

For each size, a real explorer server is started on 127.0.0.1 and a websocket
client connects like a browser does (viser's subprotocol); then the script
moves the generatrix rotation (a slider) and a control point (a drag preview) and
times, per update:

- build: the jitted construction (spline, normals, Algorithm 1, checks);
- scene: replacing the strip meshes' vertex buffers and queueing the messages;
- metrics: the live metrics, computed on a background thread after the mesh is sent;
- wire: from the change to the arrival at the client of the message batch that holds the new mesh
  (construction + mesh update + serialization + transfer over loopback).

Run: ``python benchmarks/bench_explorer.py [--sizes 200,500,1000,2000] [--repeats 20]``.
The target is 50 ms for M up to 2000. Numbers taken on a loaded machine are inflated.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import threading
import time

import numpy as np


def _client(url: str, received: list, stop: threading.Event, ready: threading.Event) -> None:
    import viser
    import websockets

    async def run():
        proto = f"viser-v{viser.__version__}"
        async with websockets.connect(url.replace("http", "ws"), subprotocols=[proto], max_size=None) as ws:
            ready.set()
            while not stop.is_set():
                try:
                    raw = await asyncio.wait_for(ws.recv(), timeout=0.2)
                except TimeoutError:
                    continue
                received.append((time.perf_counter(), len(raw)))

    asyncio.run(run())


def bench(M: int, sides: int, repeats: int) -> dict:
    from ctubes.explorer import start
    from ctubes.explorer.design import example_design

    server = start(example_design("trefoil", K=18, M=M, sides=sides, radius=0.3))
    received: list = []
    stop, ready = threading.Event(), threading.Event()
    thread = threading.Thread(target=_client, args=(server.url, received, stop, ready), daemon=True)
    thread.start()
    ready.wait(10)
    time.sleep(1.5)  # initial scene
    mesh_bytes = M * 2 * 3 * 4  # one strip's float32 buffer
    rows = {"slider": [], "drag": []}
    try:
        for kind in ("slider", "drag"):
            Q0 = server.state.page.control_points.copy()
            for r in range(repeats):
                n0 = len(received)
                t0 = time.perf_counter()
                if kind == "slider":
                    server.state.apply(theta=float((r % 2) * 5.0))
                else:
                    server.drag_to(0, Q0[0] + [0.0, 0.0, 0.02 * (r + 1)])
                t1 = time.perf_counter()
                deadline = t1 + 5.0
                arrival = None
                while time.perf_counter() < deadline and arrival is None:
                    for t, size in received[n0:]:
                        if size >= mesh_bytes:
                            arrival = t
                            break
                    time.sleep(0.0005)
                server.wait_idle(10)
                timing = server.timings[-1]
                metrics_s = server.metrics_timings[-1] if server.metrics_timings else np.nan
                rows[kind].append((timing.build_s, timing.scene_s, metrics_s, t1 - t0,
                                   np.nan if arrival is None else arrival - t0))
                time.sleep(0.03)
            if kind == "drag":
                server.state.commit_preview()
    finally:
        stop.set()
        thread.join(5)
        server.stop()
    return {k: np.array(v) * 1e3 for k, v in rows.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="200,500,1000,2000")
    parser.add_argument("--sides", default="3,6")
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    print("explorer update latency, ms (median / max over repeats); target: wire <= 50 ms for M <= 2000")
    print(f"{'M':>5} {'N':>3} {'edit':>6} {'build':>12} {'scene':>12} {'metrics':>12} {'handler':>12} "
          f"{'wire':>12}")
    for M in (int(v) for v in args.sizes.split(",")):
        for N in (int(v) for v in args.sides.split(",")):
            result = bench(M, N, args.repeats)
            for kind, a in result.items():
                cells = [f"{statistics.median(col):6.1f}/{np.nanmax(col):5.1f}" for col in a.T]
                print(f"{M:>5} {N:>3} {kind:>6} " + " ".join(f"{c:>12}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
