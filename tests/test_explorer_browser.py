"""The explorer in a real browser: Debian's headless Chromium driven by playwright.

Each test keeps a screenshot in ``test-artifacts/`` when it fails. Latencies measured
from the page (input event -> the new revision in the page's metrics, plus one
animation frame) are printed; run with ``-s`` to see them.
"""

from __future__ import annotations

import contextlib
import io
import re
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"

pytestmark = pytest.mark.browser

if not Path(CHROMIUM).exists():
    pytest.skip(f"headless Chromium not found at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")

#: JavaScript that timestamps every key press and every change of the metrics' revision.
PROBE = """
() => {
  window.__ctubes = {t0: null, latencies: [], revision: null, inputs: [], revisionTimes: []};
  const read = () => {
    const el = document.querySelector('.ctubes-revision');
    return el ? el.textContent : null;
  };
  window.__ctubes.revision = read();
  // The oldest input not yet answered by a new revision: a conservative latency under coalescing.
  const mark = () => {
    const now = performance.now();
    window.__ctubes.inputs.push(now);
    if (window.__ctubes.t0 === null) window.__ctubes.t0 = now;
  };
  document.addEventListener('keydown', mark, true);
  document.addEventListener('pointerdown', mark, true);
  window.__ctubes.trackMoves = () => document.addEventListener('pointermove', (e) => {
    if (e.buttons) mark();
  }, true);
  new MutationObserver(() => {
    const r = read();
    if (r !== null && r !== window.__ctubes.revision) {
      window.__ctubes.revision = r;
      window.__ctubes.revisionTimes.push(performance.now());
      if (window.__ctubes.t0 !== null) {
        const t0 = window.__ctubes.t0;
        requestAnimationFrame(() => window.__ctubes.latencies.push(performance.now() - t0));
        window.__ctubes.t0 = null;
      }
    }
  }).observe(document.body, {subtree: true, childList: true, characterData: true});
}
"""


#: Init script: timestamps every message batch the page's main thread receives from viser's websocket worker,
#: to split the latency into input -> first server batch (browser -> server -> browser, including the build and
#: the mesh transfer: the mesh is the first batch an edit produces) and that arrival -> revision on screen.
WS_PROBE = """
(() => {
  const Orig = window.Worker;
  window.__ws = [];
  function Probed(...args) {
    const w = new Orig(...args);
    w.addEventListener('message', () => window.__ws.push([performance.now(), 1]));
    return w;
  }
  Probed.prototype = Orig.prototype;
  window.Worker = Probed;
})();
"""


def split_latency(page, inputs: list) -> list[tuple[float, float]]:
    """For each input time, (input -> first server batch after it, that arrival -> next revision on screen)."""
    arrivals = page.evaluate("() => window.__ws")
    revisions = page.evaluate("() => window.__ctubes.revisionTimes")
    out = []
    for t in inputs:
        a = next((ta for ta, _ in arrivals if ta >= t), None)
        r = next((tr for tr in revisions if a is not None and tr >= a), None)
        if a is not None and r is not None:
            out.append((a - t, r - a))
    return out


@pytest.fixture(scope="module")
def explorer(tmp_path_factory):
    from ctubes.explorer import start

    server = start("trefoil-lamp", out_dir=tmp_path_factory.mktemp("explorer-browser"))
    yield server
    server.stop()


@pytest.fixture(scope="module")
def browser_context():
    profile = tempfile.mkdtemp(prefix="ctubes-chromium-")
    with sync_api.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, args=ARGS, headless=True,
                                                   viewport={"width": 960, "height": 640}, accept_downloads=True)
        ctx.add_init_script(WS_PROBE)
        yield ctx
        ctx.close()
    shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="module")
def page(browser_context, explorer):
    """One page for the module (loading it costs seconds on a small machine); tests pick their tab."""
    page = browser_context.new_page()
    with artifact_on_failure(page, "page-load"):
        page.goto(explorer.url)
        page.wait_for_selector(".ctubes-revision", timeout=60_000)
        page.wait_for_timeout(500)  # first frame of the scene
    yield page
    page.close()


def show_tab(page, name: str) -> None:
    page.get_by_role("tab", name=name).click()
    page.wait_for_timeout(200)


@contextlib.contextmanager
def artifact_on_failure(page, name: str):
    """Keep a screenshot of the page when the block raises."""
    try:
        yield
    except BaseException:
        ARTIFACTS.mkdir(exist_ok=True)
        with contextlib.suppress(Exception):
            page.screenshot(path=str(ARTIFACTS / f"{name}.png"))
        raise


def canvas_pixels(page, selector: str = "canvas") -> np.ndarray:
    from PIL import Image

    png = page.locator(selector).first.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)


def wait_revision(explorer, revision: int, timeout: float = 30.0) -> None:
    deadline = time.time() + timeout
    while explorer.state.revision <= revision and time.time() < deadline:
        time.sleep(0.02)
    assert explorer.state.revision > revision, "the server did not accept the change"


def test_slider_changes_the_tube(page, explorer):
    with artifact_on_failure(page, "slider_changes_the_tube"):
        show_tab(page, "Design")
        before = canvas_pixels(page)
        sides0 = explorer.state.design.sides
        revision = explorer.state.revision
        page.evaluate(PROBE)
        thumb = page.locator(f"[role=slider][aria-valuemin='2'][aria-valuemax='12'][aria-valuenow='{sides0}']").first
        thumb.focus()
        page.keyboard.press("ArrowRight")
        wait_revision(explorer, revision)
        assert explorer.state.design.sides == sides0 + 1
        assert explorer.state.tube.N == sides0 + 1
        page.wait_for_function("() => window.__ctubes.latencies.length > 0", timeout=30_000)
        page.wait_for_timeout(500)
        after = canvas_pixels(page)
        changed = np.mean(np.any(np.abs(after - before) > 24, axis=-1))
        assert changed > 0.002, f"only {changed:.4%} of the canvas changed"
        latency = page.evaluate("() => window.__ctubes.latencies[0]")
        legs = split_latency(page, page.evaluate("() => window.__ctubes.inputs"))
        split = f" (input -> first server batch {legs[0][0]:.1f} ms, -> on screen {legs[0][1]:.1f} ms)" if legs else ""
        print(f"\nslider -> new tube in page (M={explorer.state.design.M}): {latency:.1f} ms{split}")
        explorer.state.undo()


@pytest.mark.slow
def drag_report(page) -> str:
    """Pointer move -> next server batch (the new mesh) in the page, over the drag's moves."""
    inputs = page.evaluate("() => window.__ctubes.inputs")
    arrivals = [t for t, _ in page.evaluate("() => window.__ws")]
    legs = [next((a for a in arrivals if a >= t), np.nan) - t for t in inputs]
    legs = np.array([v for v in legs if np.isfinite(v)])
    if not len(legs):
        return "no server batches seen"
    return (f"pointer move -> new mesh arrives in the page, ms: median {np.median(legs):.1f}, max {legs.max():.1f} "
            f"over {len(legs)} moves (metrics refresh at most every 0.25 s while dragging)")


def screen_position(explorer, box, point) -> tuple[float, float]:
    """Pixel position of a world point in the page's canvas, from the client's camera (OpenCV convention)."""
    import viser.transforms as tf

    client = next(iter(explorer.server.get_clients().values()))
    cam = client.camera
    R = tf.SO3(np.asarray(cam.wxyz)).as_matrix()
    pc = R.T @ (np.asarray(point, dtype=float) - cam.position)
    f = (box["height"] / 2) / np.tan(cam.fov / 2)
    return box["x"] + box["width"] / 2 + f * pc[0] / pc[2], box["y"] + box["height"] / 2 + f * pc[1] / pc[2]


def visible_control_point(page, explorer) -> int:
    """The control point drawn farthest left in the view (clear of the control panel on the right)."""
    box = page.locator("canvas").first.bounding_box()
    xs = [screen_position(explorer, box, q)[0] for q in explorer.state.design.control_points]
    return int(np.argmin(xs))


def drag_control_point(page, explorer, k: int, steps: int = 10, pixels: float = 5.0) -> np.ndarray:
    """Drag the z arrow of control point ``k``'s handle upwards; returns the point's displacement."""
    q = explorer.state.design.control_points[k].copy()
    box = page.locator("canvas").first.bounding_box()
    x, y = screen_position(explorer, box, q + [0.0, 0.0, 0.7 * 0.05 * explorer._size])
    page.mouse.move(x, y)
    page.mouse.down()
    for i in range(1, steps + 1):
        page.mouse.move(x, y - pixels * i)
        page.wait_for_timeout(50)
    page.mouse.up()
    deadline = time.time() + 30
    while explorer.state._drag_start is not None or explorer._dragging is not None:
        assert time.time() < deadline, "the drag did not end"
        time.sleep(0.05)
    return explorer.state.design.control_points[k] - q


def test_dragging_a_control_point_moves_the_tube_and_is_one_undo_step(page, explorer):
    with artifact_on_failure(page, "drag"):
        show_tab(page, "Design")
        page.mouse.click(150, 560)  # dismiss focus from the panel
        undo_before = len(explorer.state._undo)
        revision = explorer.state.revision
        page.evaluate(PROBE)
        page.evaluate("() => window.__ctubes.trackMoves()")
        k = visible_control_point(page, explorer)
        moved = drag_control_point(page, explorer, k)
        assert moved[2] > 0 and np.allclose(moved[:2], 0.0, atol=1e-6 * explorer._size), moved  # float32 in the page
        assert explorer.state.revision >= revision + 2  # previews while dragging
        assert len(explorer.state._undo) == undo_before + 1  # ... and one undo step
        Q = explorer.state.design.control_points
        d = explorer.state.design
        if d.symmetry == "rotation":
            from ctubes.explorer.symmetry import images

            for j, R in images(Q, k, **d.symmetry_args()):
                assert np.allclose(Q[j], R @ Q[k], atol=1e-9)
        page.wait_for_timeout(300)
        print(f"\ndrag (M={d.M}): {drag_report(page)}")
        assert explorer.state.undo()


@pytest.mark.slow
def test_latency_from_the_page_at_M_2000(page, explorer):
    with artifact_on_failure(page, "latency_at_M_2000"):
        show_tab(page, "Design")
        m_input = page.get_by_label("M", exact=True)
        m_input.fill("2000")
        m_input.press("Enter")
        deadline = time.time() + 60
        while explorer.state.design.M != 2000 and time.time() < deadline:
            time.sleep(0.05)
        assert explorer.state.design.M == 2000
        page.wait_for_timeout(1500)
        page.evaluate(PROBE)
        thumb = page.locator("[role=slider][aria-valuemin='-180']").first
        thumb.focus()
        latencies = []
        for n in range(8):
            revision = explorer.state.revision
            page.keyboard.press("ArrowRight")
            wait_revision(explorer, revision)
            page.wait_for_function(f"() => window.__ctubes.latencies.length > {n}", timeout=30_000)
            latencies.append(page.evaluate(f"() => window.__ctubes.latencies[{n}]"))
        server_side = [t.build_s + t.scene_s for t in list(explorer.timings)[-8:]]
        print(f"\nM=2000 slider -> new revision in page (+1 frame), ms: median {np.median(latencies):.1f}, "
              f"max {np.max(latencies):.1f}; server build+scene median {1e3 * np.median(server_side):.1f} ms "
              "(measured under shared load)")
        assert len(latencies) == 8 and all(v > 0 for v in latencies)
        assert explorer.state.tube.M == 2000
        legs = np.array(split_latency(page, page.evaluate("() => window.__ctubes.inputs")))
        if len(legs):
            print(f"  split (median): input -> first server batch arrives {np.median(legs[:, 0]):.1f} ms; "
                  f"arrival -> revision on screen {np.median(legs[:, 1]):.1f} ms")
        page.mouse.click(150, 560)
        page.evaluate(PROBE)
        page.evaluate("() => window.__ctubes.trackMoves()")
        moved = drag_control_point(page, explorer, visible_control_point(page, explorer), steps=20)
        assert moved[2] > 0
        print(f"M=2000 drag: {drag_report(page)}")
        while explorer.state.design.M == 2000 and explorer.state.undo():
            pass


def test_bad_value_shows_a_message_and_keeps_the_tube(page, explorer):
    with artifact_on_failure(page, "bad_value"):
        show_tab(page, "Design")
        vertices = explorer.state.tube.vertices.copy()
        radius = explorer.state.design.radius
        field = page.get_by_label("radius", exact=True)
        field.fill("-1")
        field.press("Enter")
        page.wait_for_function("() => (document.querySelector('#ctubes-error') || {}).textContent"
                               " && document.querySelector('#ctubes-error').textContent.includes('radius')",
                               timeout=30_000)
        text = page.locator("#ctubes-error").inner_text()
        assert re.search(r"radius: expected a number in \[1e-06, 1e\+06\], received -1", text), text
        assert explorer.state.design.radius == radius
        assert np.array_equal(explorer.state.tube.vertices, vertices)
        pixels = canvas_pixels(page)
        assert np.mean(np.any(pixels < 200, axis=-1)) > 0.005  # the tube is still drawn
        revision = explorer.state.revision
        explorer.state.apply(theta=2.0)
        assert explorer.state.revision == revision + 1 and explorer.state.error is None
        explorer.state.undo()


def test_optimize_lowers_the_objective(page, explorer):
    with artifact_on_failure(page, "optimize"):
        show_tab(page, "Optimize")
        iters = page.get_by_label("max iterations", exact=True)
        iters.fill("15")
        iters.press("Enter")
        page.wait_for_timeout(300)
        page.get_by_role("button", name="Optimize", exact=True).click()
        done = "#ctubes-optimize[data-status='converged'], #ctubes-optimize[data-status='max_iterations']"
        page.wait_for_selector(done, timeout=180_000)
        hist = explorer.objective_history
        assert len(hist) >= 2 and hist[-1] < hist[0], hist
        text = page.locator("#ctubes-optimize").inner_text()
        assert "objective" in text
        explorer.state.undo()


def test_save_writes_a_design_file_that_rebuilds_the_tube(page, explorer, tmp_path):
    from ctubes.design import load_design, tube_params

    with artifact_on_failure(page, "save"):
        show_tab(page, "Files")
        target = tmp_path / "from-the-page.toml"
        field = page.locator("xpath=//*[text()='design file']/ancestor::div[.//input][1]//input").first
        field.fill(str(target))
        field.press("Enter")
        page.wait_for_timeout(300)
        page.get_by_role("button", name="Save design", exact=True).click()
        page.wait_for_selector("#ctubes-files[data-ok='true']", timeout=30_000)
        assert target.is_file()
        rebuilt = tube_params(load_design(str(target))).tube()
        assert np.allclose(rebuilt.vertices, explorer.state.tube.vertices, atol=1e-12)
        with page.expect_download(timeout=30_000) as info:
            page.get_by_role("button", name="Download design file", exact=True).click()
        downloaded = Path(info.value.path()).read_text()
        assert downloaded == target.read_text()


def test_standalone_snapshot_draws_the_tube_without_a_server(browser_context, tmp_path):
    from ctubes.explorer.design import example_design
    from ctubes.explorer.pipeline import build
    from ctubes.explorer.snapshot import write_html

    path = tmp_path / "snapshot.html"
    write_html(build(example_design("trefoil", K=18, M=300, radius=0.3)).tube, path, title="trefoil")
    page = browser_context.new_page()
    try:
        with artifact_on_failure(page, "snapshot"):
            page.route("**/*", lambda route: route.abort() if not route.request.url.startswith("file:")
                       else route.continue_())  # prove it needs nothing from the network
            page.goto(path.as_uri())
            page.wait_for_function("() => Number(document.getElementById('ctubes-canvas').dataset.drawn) >= 1")
            before = canvas_pixels(page)
            assert np.mean(np.any(before < 200, axis=-1)) > 0.01  # the tube covers part of the view
            box = page.locator("#ctubes-canvas").bounding_box()
            page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
            page.mouse.down()
            page.mouse.move(box["x"] + box["width"] / 2 + 120, box["y"] + box["height"] / 2 + 40, steps=6)
            page.mouse.up()
            page.wait_for_timeout(200)
            after = canvas_pixels(page)
            assert np.mean(np.any(np.abs(after - before) > 24, axis=-1)) > 0.005  # orbiting redraws the view
    finally:
        page.close()
