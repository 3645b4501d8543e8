"""Issue 13 in a real browser (headless Debian Chromium via playwright): one test per bug A-H, and a random
GUI session of 300 events with a fixed seed.

Each test drives the page as a user would (typing into boxes, dragging thumbs, clicking buttons) and checks the
server's state and the page's text afterwards. The launch is that of ``tests/test_explorer_browser.py``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
import shutil
import subprocess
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


#: The random session's window. Chromium draws WebGL on the CPU here, at a cost in proportion to the canvas' pixels,
#: and the page draws throughout the session: at 480×360 the session took 41-51 s and 29-36 s of Chromium's CPU,
#: at 960×720 70-73 s and 43 s (load 13-15). The session is about the server; the other tests keep 960×720.
SESSION_VIEWPORT = (480, 360)


@contextlib.contextmanager
def chromium_context(viewport=(960, 720)):
    """Headless Chromium with the page probe and the GUI driver (:data:`PAGE_GUI`) in every page."""
    profile = tempfile.mkdtemp(prefix="ctubes-chromium-")
    with sync_api.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, args=ARGS, headless=True,
                                                   viewport={"width": viewport[0], "height": viewport[1]},
                                                   accept_downloads=True)
        ctx.add_init_script(probe.PAGE_PROBE)
        ctx.add_init_script(PAGE_GUI)
        yield ctx
        ctx.close()
    shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="module")
def browser_context():
    with chromium_context() as ctx:
        yield ctx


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
        if self._compiled is not None:  # compiled: value_and_grad calls compile() at every evaluation
            return real(self)
        time.sleep(seconds)
        return real(self) + seconds

    monkeypatch.setattr(Problem, "compile", compile_slowly)


def test_C_the_design_is_locked_while_optimizing_and_the_box_shows_the_state(browser_context, monkeypatch):
    slow_compiles(monkeypatch)
    with page_of(browser_context, name="C_edit_while_optimizing") as (page, explorer):
        r0 = explorer.state.page.radius
        show_tab(page, "Optimize")
        type_into(page, "max iterations", 3)  # the lock is checked while compiling; the run itself need not be long
        wait_for(lambda: explorer.state.page.max_iterations == 3, what="max iterations")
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
        # the status and the buttons are separate GUI updates: under load the page can show one before the other
        optimize = page.get_by_role("button", name="Optimize", exact=True)
        wait_for(optimize.is_enabled, timeout=5, what="Optimize enabled again after Stop")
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
        drained(explorer)  # every value of the drag applied, however slowly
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
        # A narrow panel: the box that clips the metrics (the panel's first overflow-hidden ancestor) made 150 px
        # wide. Every cell, the bound column included, must then lie inside it; an unwrapped table keeps its
        # min-content width and runs past the clip, where the bounds are cut off.
        clip = page.evaluate("""() => {
          let n = document.querySelector('table.ctubes-metrics');
          while (n && getComputedStyle(n).overflow === 'visible') n = n.parentElement;
          n.style.width = '150px';
          const r = n.getBoundingClientRect();
          return {left: r.left, right: r.right};
        }""")
        page.wait_for_timeout(100)  # one layout
        cells = page.evaluate("""() => [...document.querySelectorAll('table.ctubes-metrics tr')].map(tr =>
          [...tr.querySelectorAll('td')].map(td => { const r = td.getBoundingClientRect();
            return {left: r.left, right: r.right, text: td.textContent}; }))""")
        assert len(cells) >= 4 and all(len(row) == 3 for row in cells)
        for row in cells:
            for c in row:
                assert clip["left"] - 1 <= c["left"] and c["right"] <= clip["right"] + 1, \
                    f"cell {c['text']!r} ends at {c['right']:.0f} px, past the panel's {clip['right']:.0f} px"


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


#: The page's buttons, with their tabs: the random session clicks every one of them.
BUTTONS = [("Design", "Undo"), ("Design", "Redo"), ("Optimize", "Optimize"), ("Optimize", "Stop"),
           ("Flat", "Refresh flat view"), ("Flat", "Lay out on sheets (fabrication)"), ("Flat", "Cancel layout"),
           ("Files", "Save design"), ("Files", "Export fabrication files"), ("Files", "Download design file"),
           ("Files", "Download fabrication files (zip)"), ("Files", "Download HTML snapshot")]
#: Number boxes: (tab, label, values a user may type, in range or not). In-range M and sides stay in two
#: kernel buckets each (the construction compiles per bucket), and in-range iteration limits are small so an
#: Optimize ends in a moment; every other value is out of range or not a number, refused before any allocation.
NUMBERS = {
    "radius": ("Design", [0.05, 0.2, 0.45, 0.6, 1.5, -1, 0, 1e7, 1e12, "nan", "inf", "", "abc"]),
    "M": ("Design", [40, 64, 300, -5, 3, 7, 5001, 10 ** 9, 2.5, "nan", "", "abc"]),
    "K": ("Design", [5, 8, 13, 40, -5, 2, 201, 10 ** 9, 7.5, "nan", ""]),
    "sides": ("Design", [2, 3, 5, 8, 1, 25, 10 ** 6, "abc"]),
    "rotation (deg)": ("Design", [-90, 0, 12.5, 170, 100000, -1e9, "nan", "abc"]),
    "apex value": ("Design", [0.5, 1.0, 1.7, -10.5, 11, 1e9, "nan"]),
    "symmetry order": ("Design", [2, 3, 6, 1, 25, 1000, "abc"]),
    "max iterations": ("Optimize", [1, 2, 3, 5, -5, 10 ** 7, 1.5, "nan", "abc"]),
}
SLIDERS = ["sides", "rotation (deg)", "K", "apex value", "symmetry order"]
WEIGHTS = ["target_fit", "closure", "pointwise_fit", "self_repulsion", "diameter", "gluing_edges"]

#: Init script: drives the controls from inside the page, one call per user action and no waiting for
#: "actionability" (playwright's fill and click wait two animation frames for a stable box, and a frame costs
#: 25-80 ms in software WebGL here). A locked (disabled) control is reported and skipped at once, as a user sees
#: it greyed out. Typing sets the box's text as the keyboard does (the native setter, an input event) and presses
#: Enter; a burst types many values into one box back to back.
PAGE_GUI = """
(() => {
  const setter = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, 'value').set;
  const labelled = (label) => [...document.querySelectorAll('label')].find(l => l.textContent.trim() === label);
  const near = (label, selector) => {
    let node = labelled(label);
    while (node && !node.querySelector(selector)) node = node.parentElement;
    return node ? node.querySelectorAll(selector) : [];
  };
  const field = (label) => {
    const lab = labelled(label);
    const own = lab && document.getElementById(lab.htmlFor);
    if (own && own.tagName === 'INPUT' && own.type !== 'hidden') return own;
    const inputs = near(label, 'input:not([type=hidden])');
    return inputs[inputs.length - 1];
  };
  const soon = async (find) => {  // a tab's controls are rendered a moment after it is selected
    for (let t = 0; t < 200; t++) {
      const found = find();
      if (found) return found;
      await new Promise(r => setTimeout(r, 10));
    }
    return null;
  };
  const key = (el, k) => {
    for (const type of ['keydown', 'keyup'])
      el.dispatchEvent(new KeyboardEvent(type, {key: k, code: k, bubbles: true, cancelable: true}));
  };
  window.__ctubesGui = {
    tab(name) {
      const tab = [...document.querySelectorAll('[role=tab]')].find(t => t.textContent.trim() === name);
      if (!tab) return 'missing';
      if (tab.getAttribute('aria-selected') !== 'true') {
        for (const type of ['pointerdown', 'mousedown', 'pointerup', 'mouseup'])
          tab.dispatchEvent(new MouseEvent(type, {bubbles: true, cancelable: true, button: 0}));
        tab.click();
      }
      return 'done';
    },
    async type(label, values) {
      const out = [];
      for (const value of values) {
        const el = await soon(() => field(label));
        if (!el) { out.push('missing'); continue; }
        if (el.disabled || el.readOnly) { out.push('disabled'); continue; }
        el.focus();
        setter.call(el, String(value));
        el.dispatchEvent(new Event('input', {bubbles: true}));
        key(el, 'Enter');
        out.push('done');
      }
      return out.join(',');
    },
    async drag(label, fractions) {  // press the thumb, move to each fraction of the track, let go
      const thumb = await soon(() => near(label, '[role=slider]')[0]);
      if (!thumb) return 'missing';
      if (thumb.getAttribute('aria-disabled') === 'true') return 'disabled';
      const root = thumb.closest('.mantine-Slider-root');
      const track = root.querySelector('.mantine-Slider-track') || root;
      const b = track.getBoundingClientRect(), t = thumb.getBoundingClientRect();
      const at = (x, buttons) => ({bubbles: true, cancelable: true, clientX: x, clientY: b.y + b.height / 2,
                                   button: 0, buttons, pointerId: 1, isPrimary: true, pointerType: 'mouse'});
      const send = (target, type, x, buttons) => target.dispatchEvent(
        new (type.startsWith('pointer') ? PointerEvent : MouseEvent)(type, at(x, buttons)));
      let x = t.x + t.width / 2;
      send(track, 'pointerdown', x, 1);
      send(track, 'mousedown', x, 1);
      for (const f of fractions) {
        x = b.x + f * b.width;
        send(window, 'pointermove', x, 1);
        send(window, 'mousemove', x, 1);
        await new Promise(r => setTimeout(r, 5));  // a fast hand: a move every few ms
      }
      send(window, 'pointerup', x, 0);
      send(window, 'mouseup', x, 0);
      return 'done';
    },
    async click(name) {
      const b = await soon(() => [...document.querySelectorAll('button')].find(e => e.textContent.trim() === name));
      if (!b) return 'missing';
      if (b.disabled) return 'disabled';
      b.click();
      return 'done';
    },
    async act(tab, kind, args) {  // select the tab, then one action: one round trip to the page per user action
      if (this.tab(tab) !== 'done') return 'missing';
      return kind === 'tab' ? 'done' : this[kind](...args);
    },
    enabled(name) {
      const b = [...document.querySelectorAll('button')].find(e => e.textContent.trim() === name);
      return !!b && !b.disabled;
    },
  };
})();
"""


def gui(page, action: str, *args) -> str:
    """Call ``window.__ctubesGui.<action>(*args)`` (see :data:`PAGE_GUI`); its status ('done', 'disabled', ...)."""
    return page.evaluate(f"(a) => window.__ctubesGui.{action}(...a)", list(args))


def random_plan(rng: random.Random, n: int) -> list[tuple]:
    """``n`` user actions drawn from ``rng`` alone (not from the page's state), so a seed is one session.

    Every button is clicked at least once (at a random place in the session), whatever the seed.
    """
    plan = []
    for _ in range(n - len(BUTTONS)):
        kind = rng.choice(["number", "number", "slider", "button", "burst", "slider burst", "tab", "weight", "then"])
        if kind == "number":
            label = rng.choice(sorted(NUMBERS))
            plan.append(("type", NUMBERS[label][0], label, [rng.choice(NUMBERS[label][1])]))
        elif kind == "burst":  # rapid values into one box
            plan.append(("type", "Design", "radius", [round(rng.uniform(0.1, 0.6), 3)
                                                      for _ in range(rng.randint(5, 15))]))
        elif kind in ("slider", "slider burst"):  # a slow drag over a few values, or a fast one over many
            moves = rng.randint(1, 6) if kind == "slider" else rng.randint(10, 30)
            plan.append(("drag", "Design", rng.choice(SLIDERS), [round(rng.random(), 3) for _ in range(moves)]))
        elif kind == "weight":
            plan.append(("type", "Optimize", rng.choice(WEIGHTS), [rng.choice([0, 0.5, 1, 2.5, -1, 1e300, "nan"])]))
        elif kind == "tab":
            plan.append(("tab", rng.choice(["Design", "Optimize", "Flat", "Files"])))
        elif kind == "then":  # a button that a first one enables: Stop a starting run, Redo an Undo
            pairs = [("then", "Optimize", "Optimize", "Stop")] + 3 * [("then", "Design", "Undo", "Redo")]
            plan.append(rng.choice(pairs))
        else:
            plan.append(("click", *rng.choice(BUTTONS)))
    for button in BUTTONS:
        plan.insert(rng.randrange(len(plan) + 1), ("click", *button))
    return plan


def run_action(page, explorer, action: tuple) -> str:
    """Do one planned action in the page; its status ('done', or why it was skipped)."""
    kind, tab, *rest = action
    if kind == "tab":
        return gui(page, "act", tab, "tab", [])
    if kind in ("type", "drag"):
        label, values = rest
        status = gui(page, "act", tab, kind, [label, values]).split(",")[-1]
        if status == "disabled" and explorer.optimizer.running:
            # Locked while optimizing: the user does what the lock note says, presses Stop to edit (else most of
            # the session would be spent on a locked page while runs compile).
            gui(page, "act", "Optimize", "click", ["Stop"])
        return status
    if kind == "click":
        return gui(page, "act", tab, "click", [rest[0]])
    first, second = rest
    status = gui(page, "act", tab, "click", [first])
    if status != "done":
        return status
    # The server enables the second button (a run that did start, an undo that did happen): wait for it to say
    # so, not for a timeout; later edits may have taken the chance away (a queued edit clears the redo stack).
    explorer._edits.wait_idle(10)  # the first click has been handled
    if (explorer.optimizer.running if second == "Stop" else explorer.state.can_redo):
        with contextlib.suppress(sync_api.TimeoutError):
            page.wait_for_function(f"() => window.__ctubesGui.enabled({second!r})", timeout=5_000)
    return gui(page, "click", second)


def drained(explorer, quiet_s: float = 0.3, timeout: float = 60.0) -> None:
    """Wait until the server has applied every edit the page sent and its background threads are idle."""
    deadline = time.time() + timeout
    while True:
        revision = explorer.state.revision
        assert explorer.wait_idle(max(deadline - time.time(), 0.1)), "the server did not become idle"
        time.sleep(quiet_s)  # messages still on their way from the page's websocket worker
        if explorer.state.revision == revision and explorer.wait_idle(0.1):
            return
        assert time.time() < deadline, "the server kept applying edits"


def test_random_plan_is_one_session_per_seed_and_clicks_every_button():
    plan = random_plan(random.Random(13), 300)
    assert plan == random_plan(random.Random(13), 300)
    clicked = {a[2] for a in plan if a[0] == "click"} | {b for a in plan if a[0] == "then" for b in a[2:]}
    assert clicked == {name for _, name in BUTTONS}
    typed = [(a[2], v) for a in plan if a[0] == "type" for v in a[3]]
    assert {label for label, _ in typed} >= set(NUMBERS)
    assert any(v in ("nan", "", "abc") or (isinstance(v, (int, float)) and abs(v) >= 1e7) for _, v in typed)
    assert any(a[0] == "type" and len(a[3]) >= 5 for a in plan)  # rapid bursts
    assert any(a[0] == "drag" and len(a[3]) >= 10 for a in plan)


def gui_session(browser_context, out_dir) -> dict:
    """The 300-event session of :func:`test_random_gui_session_of_300_events`, then a final edit; what it found.

    Runs in a process of its own (``python tests/test_explorer_issue13.py --gui-session ...``), so that its
    memory is the server's alone. Raises if the server does not become idle or the final edit is not sent.
    """
    from ctubes.explorer.design import example_design

    plan = random_plan(random.Random(13), 300)
    design = example_design("trefoil", K=8, M=40, sides=3, radius=0.3)
    with page_of(browser_context, design, out_dir=out_dir, name="random_gui") as (page, explorer):
        page.on("dialog", lambda d: d.dismiss())
        assert run_action(page, explorer, ("type", "Optimize", "max iterations", [2])) == "done"
        t0 = time.time()
        status = [run_action(page, explorer, action) for action in plan]
        elapsed = time.time() - t0
        for _ in range(5):  # an Optimize click still on its way (its handler is not on the edit queue) may start
            explorer.optimizer.cancel()  # one more run after a first cancel
            drained(explorer)
            if not explorer.optimizer.running:
                break
        found = {"elapsed": elapsed, "drained": time.time() - t0, "status": status,
                 "optimizing": explorer.optimizer.running, "rss_session": rss_bytes()}
        # Alive: a final edit reaches the page: the server has built it and sent the new mesh, and the page's main
        # thread has received that message batch.
        revision = explorer.state.revision
        target = 0.123 if explorer.state.page.radius != 0.123 else 0.124
        page.evaluate(probe.RESET)
        t1 = time.time()
        assert run_action(page, explorer, ("type", "Design", "radius", [target])) == "done"
        wait_for(lambda: any(t.revision > revision for t in list(explorer.timings)), timeout=10,
                 what=f"the final edit's mesh to be sent (state error: {explorer.state.error!r}, optimizing: "
                      f"{explorer.optimizer.running}, radius {explorer.state.page.radius})")
        sent = next(t.sent_at for t in list(explorer.timings) if t.revision > revision)
        page.wait_for_function(f"() => window.__ctubesProbe.batches.some(t => performance.timeOrigin + t >= "
                               f"{1e3 * sent})", timeout=10_000)
        found.update(shown=time.time() - t1, sent=sent - t1, radius=explorer.state.page.radius, target=target)
        page.wait_for_function(f"() => (document.querySelector('.ctubes-revision') || {{}}).textContent"
                               f" && Number(document.querySelector('.ctubes-revision').textContent.split(' ')[1])"
                               f" > {revision}", timeout=10_000)  # and its metrics
        found["rss"] = rss_bytes()
    return found


def test_random_gui_session_of_300_events(tmp_path):
    """Issue 13's acceptance session: 300 random events (seed 13); afterwards the server is alive, its memory is
    <= 2 GB, its log has no traceback, and a final edit reaches the page within 2 s.

    The server (and the session driving it) runs in a fresh process: under pytest-xdist this one also holds every
    test run before it, 2.8 GB of which the server owns nothing.
    """
    out = tmp_path / "session.json"
    proc = subprocess.run([sys.executable, __file__, "--gui-session", str(tmp_path / "out"), str(out)],
                          capture_output=True, text=True, timeout=900)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-5000:]
    found = json.loads(out.read_text())
    status = found["status"]
    print(f"\n300 random events in {found['elapsed']:.1f} s ({status.count('done')} done, "
          f"{status.count('disabled')} on locked controls), drained after {found['drained']:.1f} s; final edit in "
          f"the page after {found['shown']:.2f} s (sent after {found['sent']:.2f} s); server process RSS "
          f"{found['rss_session'] / 2 ** 30:.2f} GB after the session, {found['rss'] / 2 ** 30:.2f} GB at the end")
    plan = random_plan(random.Random(13), 300)
    assert status.count("missing") == 0, [a for a, s in zip(plan, status, strict=True) if s == "missing"]
    assert not found["optimizing"]
    assert found["rss"] <= 2 * 1024 ** 3  # the bound, on the server's own process
    assert found["radius"] == found["target"]
    assert found["shown"] <= 2.0
    assert "Traceback" not in log, log[-3000:]


@contextlib.contextmanager
def _raster_nesting():
    """What tests/conftest.py's autouse fixture does for every test, for the session's own process."""
    from ctubes.fabrication import nest, nestcache

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(nestcache, "folder", lambda: None)
        mp.setattr(nest, "sparrow_nest", lambda *args, **kwargs: None)
        mp.setattr(nest, "available", lambda: False)
        yield


if __name__ == "__main__" and sys.argv[1:2] == ["--gui-session"]:  # the session's own process (see the test)
    with _raster_nesting(), chromium_context(SESSION_VIEWPORT) as _context:
        _found = gui_session(_context, sys.argv[2])
    Path(sys.argv[3]).write_text(json.dumps(_found))
