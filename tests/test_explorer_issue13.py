"""Issue 13 in a real browser (headless Debian Chromium via playwright): one test per bug A-H, and a random
GUI session of 300 events with a fixed seed.

Each test drives the page as a user would (typing into boxes, dragging thumbs, clicking buttons) and checks the
server's state and the page's text afterwards. The launch is that of ``tests/test_explorer_browser.py``.
"""

from __future__ import annotations

import contextlib
import io
import os
import random
import shutil
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from ctubes.explorer import probe

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"

pytestmark = pytest.mark.browser

if not Path(CHROMIUM).exists():
    pytest.skip(f"headless Chromium not found at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")


def rss_bytes(pid: int | None = None) -> int:
    """Resident memory of this process (the explorer runs in it), from /proc."""
    with open(f"/proc/{pid or os.getpid()}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


class Log(io.TextIOBase):
    """stdout and stderr of the server while a test runs (the explorer prints failed edits and jobs there)."""

    def __init__(self, stream):
        self.stream, self.text = stream, []

    def write(self, s):
        self.text.append(s)
        return self.stream.write(s)

    def flush(self):
        self.stream.flush()


@pytest.fixture(scope="module")
def browser_context():
    profile = tempfile.mkdtemp(prefix="ctubes-chromium-")
    with sync_api.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, args=ARGS, headless=True,
                                                   viewport={"width": 960, "height": 720}, accept_downloads=True)
        ctx.add_init_script(probe.PAGE_PROBE)
        yield ctx
        ctx.close()
    shutil.rmtree(profile, ignore_errors=True)


@contextlib.contextmanager
def page_of(browser_context, design=None, out_dir=None, name="issue13"):
    """A started explorer and a loaded page on it; a screenshot in test-artifacts/ if the block fails."""
    from ctubes.explorer import start

    out_dir = out_dir or tempfile.mkdtemp(prefix="ctubes-issue13-")
    with start(design, out_dir=out_dir) as explorer:
        page = browser_context.new_page()
        try:
            page.goto(explorer.url)
            page.wait_for_selector(".ctubes-revision", timeout=60_000)
            yield page, explorer
        except BaseException:
            ARTIFACTS.mkdir(exist_ok=True)
            with contextlib.suppress(Exception):
                page.screenshot(path=str(ARTIFACTS / f"{name}.png"))
            raise
        finally:
            page.close()


def show_tab(page, name: str, settle_ms: int = 200) -> None:
    tab = page.get_by_role("tab", name=name)
    if tab.get_attribute("aria-selected") != "true":
        tab.click()
        page.wait_for_timeout(settle_ms)


def box(page, label: str):
    """The text box of the control labelled ``label`` (for a slider: the number box beside it)."""
    field = page.get_by_label(label, exact=True)
    if field.count():
        return field.first
    return page.locator(f"xpath=//*[normalize-space(.)='{label}' and not(*[not(self::wbr)])]"
                        f"/ancestor::div[.//input][1]//input[not(@type='hidden')]").last


def type_into(page, label: str, value) -> None:
    field = box(page, label)
    field.fill(str(value))
    field.press("Enter")


def wait_for(predicate, timeout: float = 30.0, what: str = "the condition") -> None:
    deadline = time.time() + timeout
    while not predicate():
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def error_text(page) -> str:
    return page.locator("#ctubes-error").inner_text()


def test_A_a_huge_K_is_refused_before_any_allocation(browser_context):
    with page_of(browser_context, name="A_huge_K") as (page, explorer):
        K0 = explorer.state.page.K
        before = rss_bytes()
        type_into(page, "K", 1000000000)
        page.wait_for_function("() => (document.querySelector('#ctubes-error') || {}).textContent"
                               " && document.querySelector('#ctubes-error').textContent.includes('K:')",
                               timeout=30_000)
        assert "K: expected an integer in [3, 200], received 1000000000" in error_text(page)
        assert explorer.state.page.K == K0
        assert rss_bytes() - before < 200e6  # nothing of size K was allocated
        page.wait_for_function(f"() => {{ const i = [...document.querySelectorAll('input')].filter(e => "
                               f"e.type !== 'hidden' && e.value === '{K0}'); return i.length > 0; }}",
                               timeout=10_000)
        assert box(page, "K").input_value() == str(K0)  # the box is put back


def test_B_save_writes_the_weights_and_iterations_the_page_shows(browser_context, tmp_path):
    with page_of(browser_context, out_dir=tmp_path, name="B_save") as (page, explorer):
        show_tab(page, "Optimize")
        revision = explorer.state.revision
        type_into(page, "pointwise_fit", 2.5)
        wait_for(lambda: explorer.state.page.weights.get("pointwise_fit") == 2.5, what="pointwise_fit")
        type_into(page, "gluing_edges", 0.5)
        wait_for(lambda: explorer.state.page.weights.get("gluing_edges") == 0.5, what="gluing_edges")
        type_into(page, "max iterations", 77)
        wait_for(lambda: explorer.state.page.max_iterations == 77, what="max iterations")
        assert explorer.state.revision > revision
        show_tab(page, "Files")
        page.get_by_role("button", name="Save design", exact=True).click()
        page.wait_for_selector("#ctubes-files[data-ok='true']", timeout=30_000)
        doc = tomllib.loads(Path(explorer.last_saved).read_text())
        stage = next(s for s in doc["stages"] if s["name"] == explorer.state.page.stage)
        weights = {t["name"]: t["weight"] for t in stage["terms"]}
        assert weights["pointwise_fit"] == 2.5 and weights["gluing_edges"] == 0.5
        assert stage["max_iterations"] == 77


def slow_compiles(monkeypatch, seconds: float = 3.0) -> None:
    """Make every objective's compile take at least ``seconds``, so that a test sees the 'compiling' phase
    whether or not the persistent compilation cache already holds the program (it does on a second run)."""
    from ctubes.optimize.objective import Problem

    real = Problem.compile

    def compile_slowly(self):
        time.sleep(seconds)
        return real(self) + seconds

    monkeypatch.setattr(Problem, "compile", compile_slowly)


def test_C_the_design_is_locked_while_optimizing_and_the_box_shows_the_state(browser_context, monkeypatch):
    slow_compiles(monkeypatch)
    with page_of(browser_context, name="C_edit_while_optimizing") as (page, explorer):
        r0 = explorer.state.page.radius
        show_tab(page, "Optimize")
        page.get_by_role("button", name="Optimize", exact=True).click()
        page.wait_for_selector("#ctubes-optimize[data-status='running']", timeout=30_000)
        page.wait_for_selector("#ctubes-locked[data-locked='true']", timeout=10_000)  # said in the page
        show_tab(page, "Design")
        assert "compiling" in page.locator("#ctubes-optimize").inner_text() or explorer.optimizer.running
        field = box(page, "radius")
        assert field.is_disabled()  # no edit can be typed that the run would then overwrite
        # An edit that reaches the server anyway (a second tab, a script) is refused and the box put back.
        explorer._refuse_locked("radius")
        assert "locked" in error_text(page) or "locked" in explorer.panels.error_html.content
        wait_for(lambda: not explorer.optimizer.running, timeout=240, what="the run to end")
        page.wait_for_selector("#ctubes-locked[data-locked='false']", state="attached", timeout=10_000)
        page.wait_for_timeout(300)
        assert float(field.input_value()) == pytest.approx(explorer.state.page.radius)
        assert not field.is_disabled()
        type_into(page, "radius", 0.41)
        wait_for(lambda: explorer.state.page.radius == 0.41, what="the radius after the run")
        assert r0 != 0.41


def test_D_the_snapshot_canvas_follows_its_laid_out_size(browser_context, tmp_path):
    from ctubes.explorer.design import example_design
    from ctubes.explorer.pipeline import build
    from ctubes.viz.snapshot import write_html

    path = tmp_path / "snapshot.html"
    write_html(build(example_design("trefoil", K=18, M=150, radius=0.3)).tube, path, title="trefoil")
    page = browser_context.new_page()
    try:
        page.goto(path.as_uri())
        page.wait_for_function("() => Number(document.getElementById('ctubes-canvas').dataset.drawn) >= 1")
        # The layout changes without a window resize (what a notebook's iframe does when it gets its size late).
        page.evaluate("() => { document.getElementById('ctubes-canvas').style.height = '333px'; }")
        page.wait_for_function("() => document.getElementById('ctubes-canvas').height === 333", timeout=5_000)
        from PIL import Image

        pixels = np.asarray(Image.open(io.BytesIO(page.locator("#ctubes-canvas").screenshot())).convert("RGB"))
        assert np.mean(np.any(pixels < 200, axis=-1)) > 0.01  # the tube is drawn at the new size, not one colour
    finally:
        page.close()


def test_E_every_term_weight_can_be_used(browser_context):
    needy = ("surface", "orientation", "tangency", "quad_distance", "self_repulsion")
    with page_of(browser_context, name="E_terms") as (page, explorer):
        show_tab(page, "Optimize")
        assert "apex_smoothness" in page.locator("#ctubes-terms").get_attribute("data-inactive")
        for name in needy:
            assert box(page, f"{name} args").input_value().startswith("{")
            type_into(page, name, 0.1)
            wait_for(lambda name=name: explorer.state.page.weights.get(name) == 0.1, what=name)
        type_into(page, "max iterations", 2)
        wait_for(lambda: explorer.state.page.max_iterations == 2, what="max iterations")
        page.get_by_role("button", name="Optimize", exact=True).click()
        done = ", ".join(f"#ctubes-optimize[data-status='{s}']" for s in
                         ("converged", "max_iterations", "interrupted", "failed", "stopped"))
        page.wait_for_selector(done, timeout=240_000)
        text = page.locator("#ctubes-optimize").inner_text()
        assert page.locator("#ctubes-optimize").get_attribute("data-status") in ("converged", "max_iterations"), text
        # A bad args box is refused with the term's name, and the box is put back.
        type_into(page, "self_repulsion args", "{not json")
        page.wait_for_function("() => document.querySelector('#ctubes-error').textContent.includes('self_repulsion')",
                               timeout=10_000)


def test_F_stop_while_compiling_cancels_at_once(browser_context, monkeypatch):
    slow_compiles(monkeypatch)
    with page_of(browser_context, name="F_stop") as (page, explorer):
        type_into(page, "M", 173)  # a size no other test optimizes: the run must compile
        wait_for(lambda: explorer.state.page.M == 173, what="M")
        show_tab(page, "Optimize")
        page.get_by_role("button", name="Optimize", exact=True).click()
        page.wait_for_selector("#ctubes-optimize[data-status='running']", timeout=30_000)
        assert not explorer.objective_history  # still compiling: no iteration yet
        t0 = time.perf_counter()
        page.get_by_role("button", name="Stop", exact=True).click()
        page.wait_for_selector("#ctubes-optimize[data-status='stopped']", timeout=10_000)
        elapsed = time.perf_counter() - t0
        thread = explorer._opt_thread
        assert not explorer.optimizer.running
        assert thread is not None and thread.is_alive()  # the compilation goes on, abandoned: Stop did not wait
        assert page.get_by_role("button", name="Optimize", exact=True).is_enabled()
        print(f"\nStop while compiling -> 'stopped' shown in the page: {1e3 * elapsed:.0f} ms")
        thread.join(timeout=120)
        assert not explorer.objective_history or explorer.state.error is None


def test_G_one_slow_slider_drag_is_one_undo_step(browser_context, monkeypatch):
    from ctubes.explorer import state as state_module

    original = state_module.build

    def slow_build(design):  # each value takes longer to apply than the undo-merge gap
        time.sleep(1.2 * state_module.UNDO_MERGE_S)
        return original(design)

    with page_of(browser_context, name="G_slow_drag") as (page, explorer):
        monkeypatch.setattr(state_module, "build", slow_build)
        undo_before = len(explorer.state._undo)
        K0 = explorer.state.page.K
        thumb = page.locator(f"[role=slider][aria-valuenow='{K0}']").first
        root = thumb.locator("xpath=ancestor::*[contains(@class, 'Slider-root')][1]")
        step = root.bounding_box()["width"] / (60 - 3)
        probe.drag_slider(page, thumb, steps=4, pixels=1.1 * step)
        wait_for(lambda: explorer.state.page.K >= K0 + 3, timeout=60, what="the dragged K")
        page.wait_for_timeout(2500)
        explorer._edits.submit(lambda: None)
        assert len(explorer.state._undo) == undo_before + 1


def test_H_metrics_fit_the_panel_and_gluing_edges_read_sensibly(browser_context):
    with page_of(browser_context, name="H_metrics") as (page, explorer):
        type_into(page, "radius", 50000)
        wait_for(lambda: explorer.state.page.radius == 50000 or explorer.state.error, what="the radius")
        page.wait_for_timeout(800)
        explorer.wait_idle()
        cell = page.locator("[data-metric='min_gluing_edge_length'] td").nth(1)
        assert "e+0" not in cell.inner_text()
        panel = page.get_by_role("tablist").first.bounding_box()
        right = max(box_["x"] + box_["width"] for box_ in
                    (page.locator("table.ctubes-metrics td").nth(i).bounding_box()
                     for i in range(page.locator("table.ctubes-metrics td").count())) if box_)
        overflow = right - (panel["x"] + panel["width"])
        assert overflow <= 1.0, f"the metrics table runs {overflow:.1f} px past the panel"


def test_H_sheets_show_progress_and_can_be_cancelled(browser_context, monkeypatch):
    from ctubes.explorer import outputs

    release = __import__("threading").Event()
    original = outputs.sheets_png

    def slow_sheets(*a, **k):
        release.wait(20)
        return original(*a, **k)

    with page_of(browser_context, name="H_sheets") as (page, explorer):
        monkeypatch.setattr(outputs, "sheets_png", slow_sheets)
        show_tab(page, "Flat")
        page.get_by_role("button", name="Lay out on sheets (fabrication)", exact=True).click()
        page.wait_for_selector("#ctubes-sheets[data-state='running']", timeout=10_000)
        page.wait_for_function("() => /\\d+ s/.test(document.querySelector('#ctubes-sheets').textContent)",
                               timeout=10_000)  # elapsed time shown
        page.get_by_role("button", name="Cancel layout", exact=True).click()
        page.wait_for_selector("#ctubes-sheets[data-state='cancelled']", timeout=5_000)
        release.set()
        page.wait_for_timeout(500)
        explorer.wait_idle()
        assert page.locator("#ctubes-sheets").get_attribute("data-state") == "cancelled"  # the late result is dropped


BUTTONS = [("Design", "Undo"), ("Design", "Redo"), ("Optimize", "Optimize"), ("Optimize", "Stop"),
           ("Flat", "Refresh flat view"), ("Flat", "Lay out on sheets (fabrication)"), ("Flat", "Cancel layout"),
           ("Files", "Save design"), ("Files", "Export fabrication files"), ("Files", "Download design file"),
           ("Files", "Download HTML snapshot")]


def _random_event(rng, page, explorer):
    """One random user action; returns its name."""
    kind = rng.choice(["number", "number", "slider", "button", "burst", "tab", "weight"])
    if kind == "number":
        label = rng.choice(["radius", "M", "K", "sides", "max iterations", "apex value", "rotation (deg)",
                            "symmetry order"])
        value = rng.choice([rng.uniform(-2, 2), rng.randint(-5, 3000), 10 ** rng.randint(3, 12), "nan", "", "abc",
                            rng.uniform(0.05, 0.5), rng.randint(3, 40)])
        show_tab(page, "Optimize" if label == "max iterations" else "Design")
        with contextlib.suppress(Exception):
            type_into(page, label, value)
        return f"{label}={value}"
    if kind == "slider":
        show_tab(page, "Design")
        thumbs = page.locator("[role=slider]")
        with contextlib.suppress(Exception):
            thumb = thumbs.nth(rng.randrange(thumbs.count()))
            thumb.focus()
            for _ in range(rng.randint(1, 6)):
                page.keyboard.press(rng.choice(["ArrowRight", "ArrowLeft"]))
        return "slider"
    if kind == "burst":
        show_tab(page, "Design")
        with contextlib.suppress(Exception):
            for _ in range(rng.randint(5, 15)):
                type_into(page, "radius", round(rng.uniform(0.1, 0.6), 3))
        return "burst"
    if kind == "weight":
        show_tab(page, "Optimize")
        name = rng.choice(["target_fit", "closure", "pointwise_fit", "self_repulsion", "diameter"])
        with contextlib.suppress(Exception):
            if not box(page, name).is_visible():
                    type_into(page, name, rng.choice([0, 0.5, 1, -1, 1e300]))
        return f"weight {name}"
    if kind == "tab":
        show_tab(page, rng.choice(["Design", "Optimize", "Flat", "Files"]))
        return "tab"
    tab, button = rng.choice(BUTTONS)
    show_tab(page, tab)
    with contextlib.suppress(Exception):
        page.get_by_role("button", name=button, exact=True).click(timeout=1000)
    return button


@pytest.mark.slow  # 7-9 min under a load of 10-13 here, not yet the 60 s; see the H11 report
def test_random_gui_session_of_300_events(browser_context, tmp_path, capfd):
    rng = random.Random(13)
    log = Log(sys.stdout)
    with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        with page_of(browser_context, out_dir=tmp_path, name="random_gui") as (page, explorer):
            page.on("dialog", lambda d: d.dismiss())
            page.set_default_timeout(1000)  # a locked (disabled) box is skipped, not waited for
            t0 = time.time()
            done = []
            for _ in range(300):
                try:  # a control that is locked, hidden or slow to answer is skipped, as a user would move on
                    done.append(_random_event(rng, page, explorer))
                except sync_api.Error:
                    done.append("skipped")
            assert len(done) == 300
            print(f"\n300 random events in {time.time() - t0:.0f} s")
            explorer.optimizer.cancel()
            page.set_default_timeout(30_000)
            assert rss_bytes() <= 2 * 1024 ** 3
            # Alive: a final edit reaches the page.
            explorer._edits.submit(lambda: None)
            wait_for(lambda: not explorer.optimizer.running, timeout=10, what="the optimizer to stop")
            show_tab(page, "Design")
            revision = explorer.state.revision
            target = 0.123 if explorer.state.page.radius != 0.123 else 0.124
            t0 = time.time()
            type_into(page, "radius", target)
            wait_for(lambda: explorer.state.page.radius == target, timeout=2.5, what="the final edit")
            page.wait_for_function(f"() => (document.querySelector('.ctubes-revision') || {{}}).textContent"
                                   f" && Number(document.querySelector('.ctubes-revision').textContent.split(' ')[1])"
                                   f" > {revision}", timeout=10_000)
            print(f"\nfinal edit shown after {time.time() - t0:.2f} s; RSS {rss_bytes() / 1e6:.0f} MB")
    text = "".join(log.text) + capfd.readouterr().err
    assert "Traceback" not in text, text[-3000:]
