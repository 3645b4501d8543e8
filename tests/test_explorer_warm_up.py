"""The explorer warms the construction kernel for generatrix sides 3-8 at the page's M once a page opens
(issue 13): in the background, and afterwards a side-count change compiles nothing."""

from __future__ import annotations

import threading
import time

import jax.monitoring
import pytest

from ctubes.explorer.design import example_design
from ctubes.explorer.edits import with_sides

websockets_sync = pytest.importorskip("websockets.sync.client")


class Compiles:
    """Counts XLA backend compilations while active (a jax monitoring listener)."""

    EVENT = "/jax/core/compile/backend_compile_duration"

    def __init__(self):
        self.events: list[str] = []
        self.active = False

    def __call__(self, event: str, duration: float, **kwargs) -> None:
        if self.active and event == self.EVENT:
            self.events.append(event)

    def __enter__(self):
        jax.monitoring.register_event_duration_secs_listener(self)
        self.active = True
        return self

    def __exit__(self, *exc):
        self.active = False
        jax.monitoring.unregister_event_duration_listener(self)


def open_page(url: str):
    """Connect as a page does: viser counts a client once it has reported its camera (that starts the warm-up)."""
    import msgspec
    import viser
    from viser import _messages as msg

    ws = websockets_sync.connect(url.replace("http", "ws"), subprotocols=[f"viser-v{viser.__version__}"],
                                 max_size=None)
    camera = msg.ViewerCameraMessage((1.0, 0.0, 0.0, 0.0), (0.0, -10.0, 0.0), 1.0, 0.01, 1000.0, 480, 640,
                                     (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    ws.send(msgspec.msgpack.encode({"type": "ViewerCameraMessage", **camera.as_serializable_dict()}))
    return ws


def test_warm_up_covers_the_kernel_buckets_and_the_metrics_of_sides_3_to_8(monkeypatch):
    """The cheap form of the test below: what the warm-up runs, recorded instead of compiled."""
    from ctubes.explorer import pipeline, server

    kernel_shapes, built, measured = set(), [], []
    monkeypatch.setattr(pipeline, "_kernel", lambda: lambda X, G0, *rest: kernel_shapes.add((len(X), len(G0))))
    pipeline.warm_up(150, 3)
    assert {(pipeline.bucket_M(150), pipeline.bucket_N(n)) for n in server.WARM_SIDES} <= kernel_shapes

    class Built:
        tube = object()

    monkeypatch.setattr(server, "build", lambda d: built.append(d.generatrix.sides) or Built())
    monkeypatch.setattr(server, "live_metrics", lambda tube, exact: measured.append(exact))
    server.warm_sides(example_design("trefoil", K=8, M=150, sides=3, radius=0.3))
    assert built == [3, 4, 5, 6, 7, 8] and measured.count(True) == 6


@pytest.mark.slow  # compiles the kernel and the metrics for six generatrices (tens of seconds on a cold cache)
def test_opening_a_page_warms_sides_3_to_8_in_the_background_and_side_changes_then_compile_nothing():
    from ctubes.explorer import start

    with start(example_design("trefoil", K=8, M=150, sides=3, radius=0.3), warm_up=True) as explorer:
        assert explorer._warm_thread is None  # nothing is compiled before a page opens
        ws = open_page(explorer.url)
        try:
            for _ in range(200):
                if explorer._warm_thread is not None:
                    break
                threading.Event().wait(0.02)
            warm = explorer._warm_thread
            assert warm is not None and warm.daemon and warm.name == "ctubes-explorer-warm-up"
            assert warm is not threading.current_thread()
            warm.join(timeout=300)
            assert not warm.is_alive()
            with Compiles() as compiles:
                for sides in (4, 5, 6, 7, 8, 3):
                    explorer.state.apply(lambda d, sides=sides: with_sides(d, sides))
                    assert explorer.wait_idle(60)  # its metrics and flat view too
                    assert explorer.state.page.N == sides and explorer.state.error is None
            assert compiles.events == []
            with Compiles() as compiles:  # the counter does count: a generatrix of 16 vertices is not warmed
                explorer.state.apply(lambda d: with_sides(d, 12))
                assert explorer.wait_idle(60)
            assert explorer.state.page.N == 12
            assert len(compiles.events) >= 1
        finally:
            ws.close()


def test_stopping_the_server_abandons_the_warm_up_before_its_next_compilation(monkeypatch):
    """Ctrl-C on `ctubes explore` waits for one compilation at most, not for every size and side count left
    (CI once killed a server after 30 s of waiting for its warm-up)."""
    from ctubes.explorer import pipeline, start

    done, first = [], threading.Event()

    def warm_up(M, N, pause=None):  # a warm-up of many slow compilations, each announced by pause()
        for k in range(1000):
            pause()
            done.append(k)
            first.set()
            threading.Event().wait(0.01)

    monkeypatch.setattr(pipeline, "warm_up", warm_up)
    with start(example_design("trefoil", K=8, M=60, sides=3, radius=0.3), warm_up=True) as explorer:
        ws = open_page(explorer.url)
        try:
            assert first.wait(30), "the warm-up did not start when the page opened"
        finally:
            ws.close()
        warm, deadline = explorer._warm_thread, time.monotonic() + 10
        while warm is None and time.monotonic() < deadline:  # the thread can announce itself before it is stored
            time.sleep(0.01)
            warm = explorer._warm_thread
        explorer.stop()
        assert not warm.is_alive()
        assert len(done) < 1000
