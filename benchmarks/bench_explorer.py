"""Explorer latency, server side: an input received -> the new tube's mesh sent to the page.

For each size, a real explorer server is started on 127.0.0.1 and a websocket client connects like a
browser does (viser's subprotocol). The client then sends the messages a page sends: a new value of the
generatrix rotation slider (``GuiUpdateMessage``) and the moves of a control point's gizmo
(``TransformControls*Message``: a drag), one at a time, each after the previous mesh arrived. Per update:

- server leg: from the input reaching the server (its handler running) to the mesh messages flushed
  (:attr:`ctubes.explorer.server.UpdateTiming.server_s`): issue 13's target, median <= 15 ms at M = 199 and
  <= 30 ms at M = 2000 (N = 3);
- build: the jitted construction (spline, normals, Algorithm 1, checks), part of the server leg;
- scene: replacing the strip meshes' vertex buffers and flushing the messages, part of the server leg;
- wire: from the client's send to the arrival of the message batch that holds the new mesh (both
  transfers over loopback and the client's decoding, in this process: an upper bound of the server leg);
- metrics: the live metrics, computed on a background thread after the mesh is sent (off the leg).

Run: ``python benchmarks/bench_explorer.py [--sizes 199,2000] [--sides 3] [--repeats 30]``.
Numbers taken on a loaded machine are inflated: look at the load printed with the table.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import threading
import time

import numpy as np

#: Issue 13's server-leg targets, ms (median), by M.
TARGET_MS = {199: 15.0, 2000: 30.0}


class Client:
    """A websocket client speaking viser's protocol on its own thread: ``send(message)``, ``received``."""

    def __init__(self, url: str):
        self.url = url.replace("http", "ws")
        self.received: list[tuple[float, int]] = []
        self._ready = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)
        self._thread.start()
        if not self._ready.wait(30):
            raise RuntimeError(f"could not connect to {self.url}")

    async def _run(self) -> None:
        import viser
        import websockets

        async with websockets.connect(self.url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:
            self._ws, self._loop = ws, asyncio.get_running_loop()
            self._ready.set()
            while not self._stop.is_set():
                try:
                    raw = await asyncio.wait_for(ws.recv(), timeout=0.2)
                except TimeoutError:
                    continue
                self.received.append((time.perf_counter(), len(raw)))

    def send(self, message) -> float:
        """Send a viser message; the ``perf_counter`` time just before it left."""
        import msgspec

        raw = msgspec.msgpack.encode({"type": type(message).__name__, **message.as_serializable_dict()})
        t = time.perf_counter()
        asyncio.run_coroutine_threadsafe(self._ws.send(raw), self._loop).result(10)
        return t

    def wait_for_mesh(self, after: int, nbytes: int, timeout: float = 10.0) -> float:
        """Arrival time of the first message of at least ``nbytes`` after the first ``after``; NaN on timeout."""
        deadline = time.perf_counter() + timeout
        while time.perf_counter() < deadline:
            for t, size in self.received[after:]:
                if size >= nbytes:
                    return t
            time.sleep(0.0002)
        return float("nan")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)


def bench(M: int, sides: int, repeats: int) -> dict:
    """``{"slider": rows, "drag": rows}``, rows ``(server leg, build, scene, wire, metrics)`` in ms."""
    from viser import _messages as msg

    from ctubes.explorer import start
    from ctubes.explorer.design import example_design

    server = start(example_design("trefoil", K=18, M=M, sides=sides, radius=0.3))
    client = Client(server.url)
    # A page counts as connected (its GUI events reach the callbacks) once it has reported its camera.
    client.send(msg.ViewerCameraMessage((1.0, 0.0, 0.0, 0.0), (0.0, -10.0, 0.0), 1.0, 0.01, 1000.0, 640, 960,
                                        (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)))
    time.sleep(1.5)  # initial scene
    mesh_bytes = 2 * M * 3 * 4  # one strip's float32 buffer
    theta = server.panels.theta._impl.uuid
    rows = {"slider": [], "drag": []}
    try:
        for kind in ("slider", "drag"):
            k = 0
            q = np.asarray(server.state.page.control_points[k], dtype=float)
            name = f"/handles/q{k}"
            if kind == "drag":
                client.send(msg.TransformControlsDragStartMessage(name))
            for r in range(repeats + 2):  # the first two warm the path (and a first compile of new buffers)
                n0 = len(client.received)
                n_timings = len(server.timings)
                if kind == "slider":
                    sent = client.send(msg.GuiUpdateMessage(theta, {"value": float((r % 2) * 5.0 + 1.0)}))
                else:
                    position = tuple(float(v) for v in q + [0.0, 0.0, 0.01 * (r + 1)])
                    sent = client.send(msg.TransformControlsUpdateMessage(name, (1.0, 0.0, 0.0, 0.0), position))
                arrival = client.wait_for_mesh(n0, mesh_bytes)
                server.wait_idle(10)
                deadline = time.perf_counter() + 5
                while len(server.timings) == n_timings and time.perf_counter() < deadline:
                    time.sleep(0.001)
                timing = server.timings[-1]
                metrics_s = server.metrics_timings[-1] if server.metrics_timings else np.nan
                if r >= 2:
                    rows[kind].append((np.nan if timing.server_s is None else timing.server_s, timing.build_s,
                                       timing.scene_s, arrival - sent, metrics_s))
                time.sleep(0.03)
            if kind == "drag":
                client.send(msg.TransformControlsDragEndMessage(name))
                server.wait_idle(10)
    finally:
        client.close()
        server.stop()
    return {kind: np.array(v) * 1e3 for kind, v in rows.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="199,2000")
    parser.add_argument("--sides", default="3")
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    load = os.getloadavg()
    print(f"explorer server leg, ms: median (max) over {args.repeats} updates; load average {load[0]:.1f} "
          f"{load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores\n")
    print("| M | N | input | server leg | target | met | build | scene | wire (upper bound) | metrics (off leg) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for M in (int(v) for v in args.sizes.split(",")):
        for N in (int(v) for v in args.sides.split(",")):
            for kind, a in bench(M, N, args.repeats).items():
                cells = [f"{np.nanmedian(col):.1f} ({np.nanmax(col):.1f})" for col in a.T]
                target = TARGET_MS.get(M)
                met = "–" if target is None else ("yes" if statistics.median(a[:, 0]) <= target else "no")
                print(f"| {M} | {N} | {kind} | {cells[0]} | {'–' if target is None else f'<= {target:g}'} | {met} "
                      f"| {' | '.join(cells[1:])} |", flush=True)


if __name__ == "__main__":
    main()
