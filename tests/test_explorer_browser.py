"""The explorer in a real browser: Debian's headless Chromium driven by playwright.

Each test keeps a screenshot in ``test-artifacts/`` when it fails. Latencies measured
from the page (input event -> the new strip buffers uploaded to WebGL and that frame
handed on, :mod:`ctubes.explorer.probe`) are printed; run with ``-s`` to see them.
``benchmarks/bench_explorer_page.py`` prints them as a table.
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

from ctubes.explorer import probe
from ctubes.explorer.probe import drag_control_point, visible_control_point

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"

pytestmark = pytest.mark.browser

if not Path(CHROMIUM).exists():
    pytest.skip(f"headless Chromium not found at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")

def read_latencies(page, explorer, M: int | None = None):
    """Each input since the last ``RESET`` -> the new tube drawn in the page (:mod:`ctubes.explorer.probe`).

    Matched causally (each input with the update its value caused) where the server knows which input an update
    applied. On a loaded machine the one update of a slider gesture can be one whose input time the server did not
    keep (an earlier update took it): then no input matches causally, and the rows are the lower bounds of the
    first strip upload after each input, which still show that the page drew the new tube after the input.
    """
    record = page.evaluate(probe.READ)
    M = explorer.state.tube.M if M is None else M
    return probe.latencies(record, M, *probe.server_times(explorer.timings)) or probe.latencies(record, M)


def wait_drawn(page, M: int, count: int = 1, timeout: float = 30_000) -> None:
    """Wait until ``count`` strip-sized vertex uploads have reached the screen (see the probe module)."""
    page.wait_for_function(
        f"() => window.__ctubesProbe.uploads.filter(u => u[1] === {probe.strip_bytes(M)} && u[2] !== null)"
        f".length >= {count}", timeout=timeout)


def report(rows) -> str:
    s = probe.summary(rows)
    return (f"median {s['median']:.1f} ms, p90 {s['p90']:.1f} ms over {s['n']} inputs; legs (medians): "
            f"input -> server built and sent {s['to_server_sent']:.1f}, -> page {s['to_page']:.1f}, "
            f"-> drawn {s['to_screen']:.1f}")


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
        ctx.add_init_script(probe.PAGE_PROBE)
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


def camera_position(explorer) -> np.ndarray:
    return np.array(next(iter(explorer.server.get_clients().values())).camera.position, dtype=float)


def test_slider_changes_the_tube(page, explorer):
    """Drag the sides slider's thumb one step with the mouse: a new tube on screen, the camera where it was."""
    with artifact_on_failure(page, "slider_changes_the_tube"):
        show_tab(page, "Design")
        before = canvas_pixels(page)
        camera = camera_position(explorer)
        sides0 = explorer.state.page.sides
        undo_before = len(explorer.state._undo)
        revision = explorer.state.revision
        page.evaluate(probe.RESET)
        thumb = page.locator(f"[role=slider][aria-valuemin='2'][aria-valuemax='12'][aria-valuenow='{sides0}']").first
        root = thumb.locator("xpath=ancestor::*[contains(@class, 'Slider-root')][1]")
        step = root.bounding_box()["width"] / (12 - 2)
        probe.drag_slider(page, thumb, steps=4, pixels=1.2 * step / 4)
        wait_revision(explorer, revision)
        assert explorer.state.page.sides == sides0 + 1
        assert explorer.state.tube.N == sides0 + 1
        wait_drawn(page, explorer.state.tube.M)
        page.wait_for_timeout(500)
        after = canvas_pixels(page)
        assert np.allclose(camera_position(explorer), camera, atol=1e-9)  # the pixels changed with the tube only
        changed = np.mean(np.any(np.abs(after - before) > 24, axis=-1))
        assert changed > 0.002, f"only {changed:.4%} of the canvas changed"
        assert len(explorer.state._undo) == undo_before + 1  # one slider gesture, one undo step
        rows = read_latencies(page, explorer)
        assert rows and all(r.total > 0 for r in rows)
        print(f"\nsides slider -> new tube drawn in the page (M={explorer.state.page.M}, new strip meshes): "
              f"{report(rows)}")
        explorer.state.undo()


def test_dragging_a_control_point_moves_the_tube_and_is_one_undo_step(page, explorer):
    with artifact_on_failure(page, "drag"):
        show_tab(page, "Design")
        page.mouse.click(150, 560)  # dismiss focus from the panel
        undo_before = len(explorer.state._undo)
        revision = explorer.state.revision
        page.evaluate(probe.RESET)
        k = visible_control_point(page, explorer)
        moved = drag_control_point(page, explorer, k)
        assert moved[2] > 0 and np.allclose(moved[:2], 0.0, atol=1e-6 * explorer._size), moved  # float32 in the page
        assert explorer.state.revision >= revision + 2  # previews while dragging
        assert len(explorer.state._undo) == undo_before + 1  # ... and one undo step
        Q = explorer.state.page.control_points
        d = explorer.state.page
        if d.symmetry == "rotation":
            from ctubes.explorer.symmetry import images

            for j, R in images(Q, k, **d.symmetry_args()):
                assert np.allclose(Q[j], R @ Q[k], atol=1e-9)
        page.wait_for_timeout(300)
        rows = read_latencies(page, explorer)
        assert len(rows) >= 5  # most moves are followed by a drawn tube
        print(f"\ndrag (M={d.M}): pointer move -> new tube drawn: {report(rows)}")
        assert explorer.state.undo()


@pytest.mark.slow
def test_latency_from_the_page_at_M_2000(page, explorer):
    with artifact_on_failure(page, "latency_at_M_2000"):
        show_tab(page, "Design")
        m_input = page.get_by_label("M", exact=True)
        m_input.fill("2000")
        m_input.press("Enter")
        deadline = time.time() + 60
        while explorer.state.page.M != 2000 and time.time() < deadline:
            time.sleep(0.05)
        assert explorer.state.page.M == 2000
        page.wait_for_timeout(1500)
        page.evaluate(probe.RESET)
        thumb = page.locator("[role=slider][aria-valuemin='-180']").first
        undo_before = len(explorer.state._undo)
        probe.drag_slider(page, thumb, steps=8)
        page.wait_for_timeout(1000)
        assert len(explorer.state._undo) == undo_before + 1
        rows = read_latencies(page, explorer, 2000)
        assert len(rows) >= 4 and all(r.total > 0 for r in rows)
        assert explorer.state.tube.M == 2000
        server_side = [t.build_s + t.scene_s for t in list(explorer.timings)[-8:]]
        print(f"\nM=2000 rotation slider -> new tube drawn: {report(rows)}; "
              f"server build + scene median {1e3 * np.median(server_side):.1f} ms")
        page.mouse.click(150, 560)
        page.evaluate(probe.RESET)
        moved = drag_control_point(page, explorer, visible_control_point(page, explorer), steps=20)
        assert moved[2] > 0
        rows = read_latencies(page, explorer, 2000)
        assert len(rows) >= 10
        print(f"M=2000 drag: pointer move -> new tube drawn: {report(rows)}")
        while explorer.state.page.M == 2000 and explorer.state.undo():
            pass


def test_bad_value_shows_a_message_and_keeps_the_tube(page, explorer):
    with artifact_on_failure(page, "bad_value"):
        show_tab(page, "Design")
        vertices = explorer.state.tube.vertices.copy()
        radius = explorer.state.page.radius
        field = page.get_by_label("radius", exact=True)
        field.fill("-1")
        field.press("Enter")
        page.wait_for_function("() => (document.querySelector('#ctubes-error') || {}).textContent"
                               " && document.querySelector('#ctubes-error').textContent.includes('radius')",
                               timeout=30_000)
        text = page.locator("#ctubes-error").inner_text()
        assert re.search(r"radius: expected a number in \[1e-06, 1e\+06\], received -1", text), text
        assert explorer.state.page.radius == radius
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
    from ctubes.viz.snapshot import write_html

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


def test_line_network_page_draws_the_graph_strips_and_rebuilds_the_preset(browser_context, tmp_path):
    """Fig. 20's hollow beam: its note is shown, and the sides slider rebuilds the beam (one mesh per graph edge)."""
    from ctubes.explorer import start

    with start("fig20-hollow-beam", out_dir=tmp_path) as beam:
        page = browser_context.new_page()
        try:
            with artifact_on_failure(page, "line_network"):
                page.goto(beam.url)
                page.wait_for_selector(".ctubes-revision", timeout=60_000)
                assert page.get_by_text("Line-network generatrix (Fig. 20)").first.is_visible()
                before = canvas_pixels(page)
                revision = beam.state.revision
                page.evaluate(probe.RESET)
                thumb = page.locator("[role=slider][aria-valuemin='2'][aria-valuemax='12'][aria-valuenow='4']").first
                thumb.focus()
                page.keyboard.press("ArrowRight")
                wait_revision(beam, revision)
                assert beam.state.page.kind == "line_network" and beam.state.tube.num_strips == 15
                wait_drawn(page, beam.state.tube.M, count=15)
                page.wait_for_timeout(300)
                changed = np.mean(np.any(np.abs(canvas_pixels(page) - before) > 24, axis=-1))
                assert changed > 0.002, f"only {changed:.4%} of the canvas changed"
        finally:
            page.close()


def test_a_tube_drawn_in_a_notebook_cell(browser_context, tmp_path):
    """``Tube._repr_html_`` (what Jupyter shows) draws the tube inside its sandboxed iframe."""
    import ctubes
    from ctubes.explorer.design import example_design
    from ctubes.explorer.pipeline import build

    assert ctubes.Tube  # a notebook reaches the API through the package root, which installs the display
    tube = build(example_design("trefoil", K=18, M=150, radius=0.3)).tube
    path = tmp_path / "cell.html"
    path.write_text(f"<!doctype html><html><body><div class='output'>{tube._repr_html_()}</div></body></html>")
    page = browser_context.new_page()
    try:
        with artifact_on_failure(page, "notebook_cell"):
            page.goto(path.as_uri())
            frame = page.frame_locator("iframe")
            frame.locator("#ctubes-canvas[data-drawn]").wait_for(timeout=30_000)
            pixels = canvas_pixels(page, "iframe")
            assert np.mean(np.any(pixels < 200, axis=-1)) > 0.01  # the tube covers part of the cell
    finally:
        page.close()
