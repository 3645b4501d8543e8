"""Explorer without a browser: design checks, the jitted pipeline, undo/redo, flat view, snapshot, server state."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ctubes
from ctubes.errors import CTubeError, InvalidInputError
from ctubes.explorer.design import Page, example_design, resample_control_points
from ctubes.explorer.edits import edit, with_K, with_M, with_max_iterations
from ctubes.explorer.flat import flat_view_png, layout, unroll_strip, unrolled_strips
from ctubes.explorer.live_metrics import live_metrics, metrics_markdown, self_intersections
from ctubes.explorer.pipeline import build
from ctubes.explorer.state import ExplorerState
from ctubes.explorer.symmetry import images, symmetric_move
from ctubes.viz.snapshot import snapshot_html, write_html

GOLDEN = Path(__file__).parent / "golden" / "explorer"
FAST = settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def trefoil(**kw) -> Page:
    return Page(example_design("trefoil", K=18, M=kw.pop("M", 120), radius=kw.pop("radius", 0.3), **kw))


# -- design --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("field, value, needle", [
    ("radius", -1.0, "radius: expected a number"),
    ("radius", float("nan"), "radius"),
    ("M", 3, "M: expected an integer in [8, 5000]"),
    ("sides", 1, "sides"),
    ("apex_mode", "wobbly", "apex_mode: expected one of"),
    ("symmetry", "glide", "symmetry"),
    ("weights", {"closure": -2.0}, "weights['closure']"),
])
def test_out_of_range_values_name_the_field(field, value, needle):
    with pytest.raises(InvalidInputError) as info:
        edit(trefoil(), **{field: value})
    assert needle in str(info.value)


def test_custom_modes_need_arrays_of_the_right_shape():
    d = trefoil()
    with pytest.raises(InvalidInputError, match=r"apex: custom apex mode needs an array of shape \(120,\)"):
        edit(d, apex_mode="custom")
    with pytest.raises(InvalidInputError, match="plane_normals"):
        edit(d, normal_mode="custom", plane_normals=np.ones((7, 3)))


@given(K=st.integers(4, 30), closed=st.booleans(), seed=st.integers(0, 10_000))
@FAST
def test_resampling_to_the_same_K_is_the_identity(K, closed, seed):
    Q = np.random.default_rng(seed).normal(size=(K, 3))
    assert np.allclose(resample_control_points(Q, closed, K), Q, atol=1e-12)


def test_changing_K_keeps_the_curve_and_M_resamples_custom_arrays():
    d = trefoil()
    d2 = Page(with_K(d.design, 36))
    assert d2.K == 36
    # The denser spline passes through the old curve: its samples stay close to it.
    X, X2 = d.directrix(), d2.directrix()
    dist = np.min(np.linalg.norm(X2[:, None] - X[None], axis=-1), axis=1)
    assert dist.max() < 0.05 * np.linalg.norm(np.ptp(X, axis=0))
    d3 = edit(d, apex_mode="custom", apex=np.linspace(1.0, 1.1, 120))
    d4 = Page(with_M(d3.design, 240))
    assert d4.apex.shape == (240,) and np.isclose(d4.apex[0], 1.0) and np.isclose(d4.apex[-1], 1.1)
    with pytest.raises(InvalidInputError, match="M"):
        with_M(d.design, 2)


# -- pipeline ------------------------------------------------------------------------------------------
@given(theta=st.floats(-180, 180), radius=st.floats(0.05, 0.5), sides=st.integers(2, 7),
       apex=st.floats(0.9, 1.1))
@FAST
def test_jitted_pipeline_matches_build_tube_and_is_planar(theta, radius, sides, apex):
    d = edit(trefoil(M=90), theta=theta, radius=radius, sides=sides, apex_mode="constant", apex_value=apex)
    try:
        ref = ctubes.build_tube(d.directrix(), d.profile(), apex=d.apex_values(), theta=np.radians(theta),
                                closed_generatrix=d.closed_generatrix)
    except CTubeError:
        with pytest.raises(CTubeError):
            build(d)
        return
    tube = build(d).tube
    assert np.allclose(tube.vertices, ref.vertices, atol=1e-9 * (1 + np.abs(ref.vertices).max()))
    assert ctubes.max_quad_nonplanarity(tube.vertices, tube.closed_generatrix) < 1e-10


def degenerate_normals(d: Page, j: int = 10) -> np.ndarray:
    """Bisector normals with plane ``j`` containing its incoming edge: eq. (3) is undefined (Fig. 7, right)."""
    P = build(d).tube.plane_normals.copy()
    X = d.directrix()
    e = X[j] - X[j - 1]
    P[j] = np.cross(e, [0.0, 0.0, 1.0])
    return P


def test_pipeline_reports_degenerate_planes_like_construct():
    d = trefoil()
    d = edit(d, normal_mode="custom", plane_normals=degenerate_normals(d))
    with pytest.raises(ctubes.DegenerateConstructionError, match=r"eq\. \(3\) denominator") as info:
        build(d)
    assert info.value.j == 10
    with pytest.raises(ctubes.DegenerateConstructionError):
        ctubes.construct(d.directrix(), ctubes.place_generatrix(d.directrix(), d.profile(),
                                                                 plane_normals=d.plane_normals), d.plane_normals)


def test_sizes_within_a_bucket_share_one_compiled_kernel():
    from ctubes.explorer.pipeline import _kernel, bucket_M, bucket_N

    kernel = _kernel()
    build(trefoil(M=150))
    before = kernel._cache_size()
    for M, K, sides in [(151, 18, 3), (200, 12, 4), (256, 30, 2)]:
        assert (bucket_M(M), bucket_N(sides)) == (256, 4)
        d = Page(example_design("trefoil", K=K, M=M, sides=sides, radius=0.3))
        tube = build(d).tube
        ref = ctubes.build_tube(d.directrix(), d.profile(), closed_generatrix=d.closed_generatrix)
        assert np.allclose(tube.vertices, ref.vertices, atol=1e-12)
    assert kernel._cache_size() == before


def test_pipeline_custom_normals_reproduce_bisectors():
    d = trefoil()
    tube = build(d).tube
    custom = build(edit(d, normal_mode="custom", plane_normals=tube.plane_normals * 3.0)).tube
    assert np.allclose(custom.vertices, tube.vertices, atol=1e-12)


# -- state ---------------------------------------------------------------------------------------------
def test_undo_redo_and_rejected_changes_keep_the_last_good_tube():
    s = ExplorerState(trefoil())
    good = s.tube.vertices.copy()
    assert s.apply(radius=0.4)
    after = s.tube.vertices.copy()
    assert not s.apply(normal_mode="custom", plane_normals=degenerate_normals(s.page))
    assert "denominator" in s.error and np.array_equal(s.tube.vertices, after)
    assert not s.apply(M=1)
    assert s.error.startswith("M:") and s.page.radius == 0.4
    assert s.apply(theta=30.0) and s.error is None
    assert s.undo() and s.page.theta == 0.0 and s.page.radius == 0.4
    assert s.undo() and np.array_equal(s.tube.vertices, good)
    assert not s.undo()
    assert s.redo() and s.redo() and s.page.theta == 30.0
    assert not s.redo()
    s.apply(sides=4)
    assert not s.can_redo  # a new change clears the redo list


def test_a_drag_is_one_undo_step():
    s = ExplorerState(trefoil())
    Q0 = s.page.control_points.copy()
    seen = []
    s.subscribe(lambda change: seen.append(change.preview))
    for dz in np.linspace(0.0, 0.5, 6):
        Q = Q0.copy()
        Q[3, 2] += dz
        s.preview(control_points=Q)
    s.commit_preview()
    assert seen == [True] * 6 + [False]
    assert s.page.control_points[3, 2] == pytest.approx(Q0[3, 2] + 0.5)
    assert s.undo() and np.array_equal(s.page.control_points, Q0)
    assert not s.can_undo


# -- symmetry ------------------------------------------------------------------------------------------
@given(angle=st.floats(0, 2 * np.pi), order=st.integers(2, 6), z=st.floats(-1, 1), seed=st.integers(0, 999))
@FAST
def test_symmetric_move_keeps_a_rotational_design_symmetric(angle, order, z, seed):
    rng = np.random.default_rng(seed)
    base = np.array([np.cos(angle), np.sin(angle), z]) * (1 + rng.random())
    R = lambda m: np.array([[np.cos(2 * np.pi * m / order), -np.sin(2 * np.pi * m / order), 0],  # noqa: E731
                            [np.sin(2 * np.pi * m / order), np.cos(2 * np.pi * m / order), 0], [0, 0, 1]])
    Q = np.array([R(m) @ base for m in range(order)])
    target = base + rng.normal(scale=0.1, size=3)
    moved = symmetric_move(Q, 0, target, "rotation", order)
    assert np.allclose(moved[0], target)
    for m in range(order):
        assert np.allclose(moved[m], R(m) @ target, atol=1e-12)


@given(axis=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.2, 1)), order=st.integers(2, 5),
       seed=st.integers(0, 999))
@FAST
def test_symmetric_move_about_any_axis_and_centre(axis, order, seed):
    from ctubes.explorer.symmetry import rotation

    rng = np.random.default_rng(seed)
    center = rng.normal(size=3)
    base = center + rng.normal(size=3)
    Q = np.array([center + rotation(axis, 2 * np.pi * m / order) @ (base - center) for m in range(order)])
    target = base + rng.normal(scale=0.1, size=3)
    moved = symmetric_move(Q, 0, target, "rotation", order, axis=axis, center=center)
    for m in range(order):
        assert np.allclose(moved[m], center + rotation(axis, 2 * np.pi * m / order) @ (target - center), atol=1e-9)


def test_design_file_symmetry_planes_are_kept():
    from ctubes.explorer.resolve import resolve_design

    design, base = resolve_design("fig15-rocking-chair")
    assert design.symmetry == "mirror" and design.mirror_normal == (0.0, 1.0, 0.0)
    Q = design.control_points
    k = int(np.argmax(Q[:, 1]))  # off the plane y = 0
    moved = symmetric_move(Q, k, Q[k] + [0.1, 0.2, 0.3], partners=None, **design.symmetry_args())
    j = int(np.argmin(np.linalg.norm(Q - Q[k] * [1, -1, 1], axis=1)))
    assert np.allclose(moved[j], moved[k] * [1, -1, 1], atol=1e-9)
    with pytest.raises(InvalidInputError, match="mirror_normal"):
        edit(design, mirror_normal=(0.0, 0.0, 0.0))


def test_mirror_partner_follows_and_points_on_the_plane_stay_there():
    Q = np.array([[1.0, 0, 0], [0.0, 1, 0], [-1.0, 0, 0], [0.0, -1, 0]])
    moved = symmetric_move(Q, 0, [1.5, 0.2, 0.1], "mirror")
    assert np.allclose(moved[2], [-1.5, 0.2, 0.1])
    moved = symmetric_move(Q, 1, [0.3, 1.2, 0.0], "mirror")
    assert moved[1, 0] == 0.0
    assert images(Q, 0, "none") == []


# -- metrics -------------------------------------------------------------------------------------------
def test_live_metrics_match_golden_values_for_the_trefoil():
    tube = build(example_design("trefoil", K=18, M=199, radius=0.3)).tube
    got = {m.name: (m.value, m.ok) for m in live_metrics(tube, exact=True)}
    golden = json.loads((GOLDEN / "trefoil_metrics.json").read_text())
    for name, (value, ok) in golden.items():
        assert got[name][1] == ok, name
        assert got[name][0] == pytest.approx(value, rel=1e-6, abs=1e-12), name


def test_fat_tube_is_flagged_as_self_intersecting():
    fat = build(trefoil(radius=1.0)).tube
    assert self_intersections(fat) > 0
    by_name = {m.name: m for m in live_metrics(fat, exact=True)}
    assert not by_name["self_intersections"].ok and "exact" in by_name["self_intersections"].text
    html = metrics_markdown(live_metrics(fat), revision=7)
    assert 'data-revision="7"' in html and 'data-metric="self_intersections" data-ok="false"' in html


# -- flat view -----------------------------------------------------------------------------------------
@given(theta=st.floats(-90, 90), sides=st.integers(3, 6), apex=st.floats(0.95, 1.05))
@FAST
def test_unrolling_keeps_every_edge_and_diagonal(theta, sides, apex):
    tube = build(edit(trefoil(M=80), theta=theta, sides=sides, apex_mode="constant", apex_value=apex)).tube
    V = tube.vertices
    scale = np.ptp(V.reshape(-1, 3), axis=0).max()
    for s, (a2, b2) in enumerate(unrolled_strips(V, True)):
        A, B = V[:, s], V[:, (s + 1) % V.shape[1]]
        pairs3 = [(A[1:], A[:-1]), (B[1:], B[:-1]), (A, B), (A[1:], B[:-1]), (B[1:], A[:-1])]
        pairs2 = [(a2[1:], a2[:-1]), (b2[1:], b2[:-1]), (a2, b2), (a2[1:], b2[:-1]), (b2[1:], a2[:-1])]
        for (p, q), (u, v) in zip(pairs3, pairs2, strict=True):
            assert np.abs(np.linalg.norm(p - q, axis=1) - np.linalg.norm(u - v, axis=1)).max() < 1e-9 * scale


def test_unrolled_quads_do_not_fold_over():
    a2, b2 = unroll_strip(*[build(trefoil()).tube.vertices[:, i] for i in (0, 1)])
    # Consecutive quads keep one orientation (signed area of each quad has one sign).
    quads = np.stack([a2[:-1], b2[:-1], b2[1:], a2[1:]], axis=1)
    x, y = quads[..., 0], quads[..., 1]
    area = 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
    assert np.all(area > 0) or np.all(area < 0)


def test_flat_view_png_shows_every_strip():
    tube = build(trefoil()).tube
    outlines = layout(unrolled_strips(tube.vertices, True))
    assert len(outlines) == 3
    png = flat_view_png(tube.vertices, True)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    from io import BytesIO

    from PIL import Image

    img = np.asarray(Image.open(BytesIO(png)).convert("RGB")).reshape(-1, 3)
    from ctubes.viz.palette import strip_color

    for s in range(3):
        assert np.any(np.all(img == strip_color(s), axis=1)), f"strip {s} colour missing"


# -- snapshot ------------------------------------------------------------------------------------------
def test_snapshot_is_self_contained_and_holds_the_tube(tmp_path):
    tube = build(trefoil(M=60)).tube
    path = tmp_path / "snap.html"
    write_html(tube, path, title="trefoil <test>")
    text = path.read_text()
    assert "<title>trefoil &lt;test&gt;</title>" in text
    assert not re.search(r"(src|href)\s*=\s*[\"']?https?:", text)
    data = json.loads(re.search(r'<script type="application/json" id="ctubes-data">(.*?)</script>', text,
                                re.S).group(1))
    assert (data["M"], data["N"]) == (60, 3)
    assert np.allclose(np.reshape(data["vertices"], (60, 3, 3)), tube.vertices, rtol=1e-5, atol=1e-6)
    with pytest.raises(InvalidInputError):
        snapshot_html(type("T", (), {"vertices": np.zeros((3, 3)), "directrix": np.zeros((3, 3)),
                                     "closed_generatrix": True})())


# -- server (no browser) -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def explorer(tmp_path_factory):
    from ctubes.explorer import start

    out = tmp_path_factory.mktemp("explorer")
    server = start("trefoil-lamp", out_dir=out)
    yield server
    server.stop()


def test_server_binds_localhost_on_a_free_port(explorer):
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+", explorer.url) and explorer.port > 0
    assert explorer.state.page.name == "trefoil-lamp" and explorer.state.page.K == 18
    assert explorer.state.page.symmetry == "rotation" and explorer.state.page.symmetry_order == 3


def test_server_updates_mesh_buffers_in_place(explorer):
    handles = list(explorer._strip_handles)
    before = handles[0].vertices.copy()
    assert explorer.state.apply(theta=15.0)
    assert explorer._strip_handles == handles  # same topology: buffers replaced, nodes kept
    assert not np.allclose(handles[0].vertices, before)
    assert np.allclose(handles[0].vertices[::2], explorer.state.tube.vertices[:, 0], atol=1e-5)
    assert explorer.state.apply(sides=4)
    assert len(explorer._strip_handles) == 4
    explorer.state.undo()
    explorer.state.undo()


@pytest.mark.parametrize("reverse", [False, True])
def test_culled_strips_face_away_from_the_directrix(reverse):
    """With back faces culled, every triangle the page draws must face out of the tube, whatever the profile's order."""
    from ctubes.core.faces import strip_triangles
    from ctubes.explorer.scene import faces_point_inward, strip_buffers, strip_side

    tube = build(example_design("trefoil", K=18, M=120, radius=0.3)).tube
    V = tube.vertices[:, ::-1] if reverse else tube.vertices
    assert strip_side(tube) == "front"
    faces = strip_triangles(tube.M, faces_point_inward(V, tube.directrix))
    for s, buf in enumerate(strip_buffers(V, True)):
        A, B, C = (buf[faces[:, i]].astype(float) for i in range(3))
        normals = np.cross(B - A, C - A)
        j = faces[:, 0] // 2  # the rung each triangle starts on
        outward = (A + B + C) / 3 - tube.directrix[j]
        assert np.all(np.sum(normals * outward, axis=1) > 0), (reverse, s)


def test_open_tubes_are_drawn_double_sided():
    from ctubes.explorer.scene import strip_side

    open_tube = build(example_design("helix", K=12, M=80, radius=0.2)).tube
    assert not open_tube.closed_directrix and strip_side(open_tube) == "double"


@pytest.mark.parametrize("M, cap", [(2, 256), (199, 256), (257, 256), (258, 256), (2000, 256), (2000, 7)])
def test_drawn_directrix_keeps_its_ends_and_at_most_the_cap(M, cap):
    from ctubes.explorer.scene import drawn_polyline

    P = np.random.default_rng(M).normal(size=(M, 3))
    Q = drawn_polyline(P, cap)
    assert len(Q) - 1 <= cap and np.array_equal(Q[0], P[0].astype(np.float32))
    assert np.array_equal(Q[-1], P[-1].astype(np.float32))
    assert len(Q) == M if M - 1 <= cap else len(Q) > cap // 2


def test_lighting_presets_and_a_bad_name(explorer):
    explorer._set_lighting("studio")
    assert explorer._hemisphere is None
    explorer._set_lighting("fast")
    assert explorer._hemisphere is not None
    with pytest.raises(ValueError, match=r"lighting: expected one of \['fast', 'studio'\], received 'dim'"):
        explorer._set_lighting("dim")


def test_server_metrics_follow_the_newest_revision(explorer):
    assert explorer.state.apply(theta=7.0)
    assert explorer.wait_idle(30)
    assert explorer.metrics_revision == explorer.state.revision
    assert f'data-revision="{explorer.state.revision}"' in explorer.metrics_html.content
    assert 'data-metric="planarity" data-ok="true"' in explorer.metrics_html.content
    explorer.state.undo()


def test_server_shows_errors_and_keeps_the_tube(explorer):
    vertices = explorer.state.tube.vertices.copy()
    explorer.state.apply(radius=-1.0)
    assert "radius: expected a number" in explorer.error_html.content
    assert np.array_equal(explorer.state.tube.vertices, vertices)
    assert explorer.radius.value == explorer.state.page.radius  # the control snaps back
    explorer.state.apply(theta=1.0)
    assert "radius" not in explorer.error_html.content
    explorer.state.undo()


def test_server_drag_is_symmetric_and_one_undo_step(explorer):
    d = explorer.state.page
    Q0 = d.control_points.copy()
    explorer._partners = images(Q0, 0, **d.symmetry_args())
    explorer._dragging = 0
    for dz in (0.1, 0.2, 0.3):
        explorer.drag_to(0, Q0[0] + [0, 0, dz])
    explorer._dragging = None
    explorer.state.commit_preview()
    Q = explorer.state.page.control_points
    moved = np.flatnonzero(np.linalg.norm(Q - Q0, axis=1) > 1e-9)
    assert len(moved) == 3 and 0 in moved  # the point and its two images under the 3-fold rotation
    assert explorer.state.undo() and np.array_equal(explorer.state.page.control_points, Q0)


def test_server_save_round_trips_through_the_design_loader(explorer, tmp_path):
    from ctubes.design import load_design, tube_params

    explorer.state.apply(theta=12.5)
    path = explorer.save(tmp_path / "saved.toml")
    assert path is not None, explorer.files_html.content
    rebuilt = tube_params(load_design(str(path))).tube()
    assert np.allclose(rebuilt.vertices, explorer.state.tube.vertices, atol=1e-12)
    (tmp_path / "a-file").write_text("")
    assert explorer.save(tmp_path / "a-file" / "bad.toml") is None  # parent is not a folder
    assert 'data-ok="false"' in explorer.files_html.content
    explorer.state.undo()


def test_server_export_and_sheet_layout_use_the_fabrication_pipeline(explorer, tmp_path):
    import zipfile
    from io import BytesIO

    from ctubes.explorer.files import zip_files

    files = explorer.export(tmp_path / "fab")
    assert files, explorer.files_html.content
    assert {"svg", "dxf"} <= set(files) and all(Path(p).is_file() for p in files.values())
    assert 'data-ok="true"' in explorer.files_html.content
    names = zipfile.ZipFile(BytesIO(zip_files(files))).namelist()
    assert sorted(names) == sorted(Path(p).name for p in files.values())
    assert explorer.update_sheets()
    match = re.search(r'data-sheets="(\d+)"', explorer.sheets_html.content)
    assert match and int(match.group(1)) >= 1 and "data:image/png;base64," in explorer.sheets_html.content
    assert '<img alt="assembly" src="data:image/png;base64,' in explorer.sheets_html.content  # where parts go


def test_server_optimize_lowers_the_objective(explorer):
    # as the page's box does (a value set from Python is the server's own sync, which the page's handlers skip)
    assert explorer.state.apply_page(lambda page: with_max_iterations(page, 15))
    explorer.update_every.value = 1
    assert explorer.start_optimize()
    assert not explorer.start_optimize()  # one run at a time
    deadline = time.time() + 120
    while explorer._opt_thread is not None and time.time() < deadline:
        time.sleep(0.2)
    assert explorer.optimize_status in {"converged", "max_iterations"}, explorer.optimize_html.content
    hist = explorer.objective_history
    assert len(hist) >= 2 and hist[-1] < hist[0]
    assert explorer.state.can_undo  # the whole run is one undo step
    explorer.state.undo()


# -- command line --------------------------------------------------------------------------------------
def test_module_entry_point_prints_the_url_and_serves_the_page(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import urllib.request

    # SIGINT back to its default in the child: a test run started in the background of a non-interactive shell
    # (`.ci/run &`) ignores SIGINT, every child inherits that, and the server would never see the Ctrl-C.
    proc = subprocess.Popen([sys.executable, "-m", "ctubes.explorer", "trefoil", "--out", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        line = proc.stdout.readline()
        match = re.search(r"http://127\.0\.0\.1:(\d+)", line)
        assert match, line + proc.stderr.read()
        with urllib.request.urlopen(match.group(0), timeout=30) as response:
            assert response.status == 200 and b"<html" in response.read().lower()
    finally:
        proc.send_signal(signal.SIGINT)
        try:  # communicate, not wait: a server blocked on writing into a full, unread pipe never exits
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
    assert proc.returncode == 0, err[-3000:]


def test_module_entry_point_writes_a_snapshot_and_reports_bad_designs(tmp_path, capsys):
    from ctubes.explorer.__main__ import main

    out = tmp_path / "lamp.html"
    assert main(["trefoil-lamp", "--snapshot", str(out)]) == 0
    assert "ctubes-data" in out.read_text()
    assert main([str(tmp_path / "missing.toml"), "--snapshot", str(out)]) == 2
    assert "no such design file" in capsys.readouterr().err


def test_resolve_design_accepts_params_design_files_and_names():
    from ctubes import regular_polygon
    from ctubes.design import load_design
    from ctubes.design import tube_params as design_tube_params
    from ctubes.explorer.resolve import resolve_design
    from ctubes.optimize import TubeParams

    params = TubeParams.from_curve("trefoil", 12, 150, regular_polygon(4, 0.25), theta=0.3)
    design, base = resolve_design(params)
    assert base is None and design.sides == 4 and design.radius == pytest.approx(0.25)
    assert np.allclose(build(design).tube.vertices, params.tube().vertices, atol=1e-12)

    lamp = load_design("trefoil-lamp")
    design, base = resolve_design(lamp)
    assert base is lamp and design.stage == lamp.stages[0]["name"]
    assert np.allclose(build(design).tube.vertices, design_tube_params(lamp).tube().vertices, atol=1e-12)

    design, base = resolve_design("figure_eight")
    assert base is None and design.name == "figure_eight" and design.closed
    with pytest.raises(CTubeError):
        resolve_design("no-such-design-or-curve")


def test_irregular_profiles_survive_the_explorer_and_the_design_file(tmp_path):
    from ctubes.design import load_design
    from ctubes.design import tube_params as design_tube_params
    from ctubes.explorer.files import save_design
    from ctubes.explorer.resolve import resolve_design
    from ctubes.optimize import TubeParams

    rectangle = np.array([[0.3, 0.1], [-0.3, 0.1], [-0.3, -0.1], [0.3, -0.1]])
    params = TubeParams.from_curve("trefoil", 12, 150, rectangle)
    design, _ = resolve_design(params)
    assert design.profile_points is not None and design.N == 4
    assert np.allclose(build(design).tube.vertices, params.tube().vertices, atol=1e-12)
    bigger = edit(design, radius=2 * design.radius)
    assert np.allclose(bigger.profile(), 2 * rectangle)
    path = save_design(bigger, tmp_path / "rect.toml")
    rebuilt = design_tube_params(load_design(str(path))).tube()
    assert np.allclose(rebuilt.vertices, build(bigger).tube.vertices, atol=1e-12)
    assert edit(design, sides=5).profile().shape == (5, 2)


def test_stop_interrupts_a_running_optimization(explorer, monkeypatch):
    explorer.max_iterations.value = 5000
    explorer.update_every.value = 1
    revision = explorer.state.revision

    class PressStopOnFirstIteration(list):
        def append(self, value):
            super().append(value)
            explorer._stop_opt.set()  # what the Stop button does, deterministically mid-run

    monkeypatch.setattr(explorer, "objective_history", PressStopOnFirstIteration())
    assert explorer.start_optimize()
    deadline = time.time() + 120
    while explorer._opt_thread is not None and time.time() < deadline:
        time.sleep(0.05)
    assert explorer.optimize_status == "interrupted", explorer.optimize_html.content
    assert len(explorer.objective_history) <= 2 and explorer.state.revision > revision
    explorer.state.undo()


EDITS = st.one_of(
    st.tuples(st.just("radius"), st.one_of(st.floats(-1.0, 1.0), st.just(float("nan")))),
    st.tuples(st.just("theta"), st.floats(-400, 400)),
    # Few distinct shapes: every new (K, M, N) compiles the pipeline once.
    st.tuples(st.just("sides"), st.sampled_from([0, 3, 4, 30])),
    st.tuples(st.just("M"), st.sampled_from([0, 60, 80, 9000])),
    st.tuples(st.just("apex_mode"), st.sampled_from(["ones", "constant", "custom", "bogus"])),
    st.tuples(st.just("apex_value"), st.floats(-3, 3)),
    st.tuples(st.just("symmetry"), st.sampled_from(["none", "rotation", "mirror", "bogus"])),
    st.tuples(st.just("K"), st.sampled_from([0, 18, 24, 500])),
)


@given(edits=st.lists(EDITS, min_size=1, max_size=8))
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_any_sequence_of_page_edits_keeps_a_good_tube_and_undoes_to_the_start(edits):
    start_design = trefoil(M=60)
    s = ExplorerState(start_design)
    start_vertices = s.tube.vertices.copy()
    for field, value in edits:
        if field == "K":
            ok = s.apply(lambda d, v=value: with_K(d, v))
        elif field == "M":
            ok = s.apply(lambda d, v=value: with_M(d, v))
        else:
            ok = s.apply(**{field: value})
        assert ok == (s.error is None)
        assert ctubes.max_quad_nonplanarity(s.tube.vertices, s.tube.closed_generatrix) < 1e-10
        assert s.tube.vertices.shape == (s.page.M, s.page.N, 3)
    while s.undo():
        pass
    assert s.page == start_design and np.array_equal(s.tube.vertices, start_vertices)


def test_quick_values_of_one_control_are_one_undo_step(monkeypatch):
    import ctubes.explorer.state as state_module

    s = ExplorerState(example_design("circle", K=8, M=40, radius=0.1))
    with s.merging("radius"):
        for r in (0.2, 0.25, 0.3):
            assert s.apply(radius=r)
    with s.merging("rotation"):  # another control: a new step
        assert s.apply(theta=10.0)
    assert len(s._undo) == 2
    with s.merging("rotation"):
        assert s.apply(theta=20.0)
    assert len(s._undo) == 2 and s.undo() and s.page.theta == 0.0 and s.page.radius == 0.3
    with s.merging("rotation"):  # an undo in between ends the run of merged values
        assert s.apply(theta=5.0)
    assert len(s._undo) == 2
    monkeypatch.setattr(state_module, "UNDO_MERGE_S", 0.0)  # values far apart in time: one step each
    with s.merging("rotation"):
        assert s.apply(theta=6.0)
    assert len(s._undo) == 3
    assert s.apply(theta=7.0) and s.apply(theta=8.0) and len(s._undo) == 5  # outside merging: every value


def test_tubes_show_themselves_in_jupyter_as_the_snapshot():
    import html as html_module

    from ctubes.variants.line_network import build_network_tube, hollow_beam_profile

    tube = build(example_design("trefoil", K=18, M=120, radius=0.3)).tube
    shown = tube._repr_html_()
    srcdoc = re.fullmatch(r'<iframe srcdoc="([^"]*)" [^>]*></iframe>', shown).group(1)
    assert html_module.unescape(srcdoc) == snapshot_html(tube, title="Tube")
    profile, edges = hollow_beam_profile(4)
    X = ctubes.sample_spline(ctubes.core.curves.sample_curve("helix", 8), 40, closed=False)
    beam = build_network_tube(X, 0.2 * profile, edges)
    assert '"edges":' + json.dumps(np.asarray(edges).tolist(), separators=(",", ":")) in \
        html_module.unescape(beam._repr_html_())  # one strip per graph edge


def test_delayed_jobs_run_once_the_control_rests():
    from ctubes.explorer.workers import LatestWorker

    worker = LatestWorker("test-worker")
    ran = []
    try:
        t0 = time.monotonic()
        for k in range(5):  # a slider dragged through five values, 20 ms apart (well within the 0.5 s rest)
            last_submit = time.monotonic() - t0  # taken before submit: the job is due 0.5 s after a later moment
            worker.submit(lambda k=k: ran.append((k, time.monotonic() - t0)), delay=0.5)
            time.sleep(0.02)
        assert worker.wait_idle(5.0)
        assert [k for k, _ in ran] == [4] and ran[0][1] >= last_submit + 0.5  # only the newest, after the rest
        worker.submit(lambda: ran.append(("now", 0.0)))
        assert worker.wait_idle(5.0) and ran[-1][0] == "now"
    finally:
        worker.stop()


def test_spaced_jobs_start_at_most_once_an_interval_and_the_newest_one_follows():
    from ctubes.explorer.workers import LatestWorker

    worker = LatestWorker("test-metrics", min_interval=0.2)
    starts = []
    try:
        t0 = time.monotonic()
        for k in range(10):  # 10 tubes in about 0.3 s
            worker.submit(lambda k=k: starts.append((k, time.monotonic() - t0)))
            time.sleep(0.03)
        submitting = time.monotonic() - t0
        assert worker.wait_idle(5.0)
        ks = [k for k, _ in starts]
        # the first at once, then at most one an interval while submitting, and the newest last
        assert ks[0] == 0 and ks[-1] == 9 and len(ks) <= 2 + int(submitting / 0.2) < len(range(10))
        assert all(b[1] - a[1] >= 0.19 for a, b in zip(starts, starts[1:], strict=False))
    finally:
        worker.stop()


def test_a_snapshot_of_several_tubes_and_grey_meshes():
    """Networks: every tube's strips and the connectors' triangles in one page, strips coloured in turn."""
    a = build(example_design("trefoil", K=18, M=40, radius=0.3)).tube
    b = build(example_design("helix", K=8, M=30, radius=0.2)).tube
    box = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float), np.array([[0, 1, 2], [0, 1, 3]]))
    text = snapshot_html([a, b], title="two", extra_meshes=[box])
    data = json.loads(re.search(r'id="ctubes-data">(.*?)</script>', text, re.S).group(1))
    Q = np.reshape(data["quads"], (-1, 5))
    assert len(Q) == a.num_strips * (a.M - 1) + b.num_strips * (b.M - 1) + 2
    assert len(data["vertices"]) == 3 * (a.M * a.N + b.M * b.N + 4) and "M" not in data
    assert sorted(set(Q[:, 4])) == [-1, *range(a.num_strips + b.num_strips)]  # grey last, then one colour a strip
    assert Q[:, :4].max() == a.M * a.N + b.M * b.N + 3
    assert f"2 tubes, {a.num_strips + b.num_strips} developable strips" in text
    with pytest.raises(InvalidInputError, match="non-empty list"):
        snapshot_html([])


def test_save_writes_every_control_the_page_shows(tmp_path):
    """Issue 13 bug B: weights of terms outside the stage, max iterations and every geometry control round-trip
    through Save -> load_design -> the explorer."""
    from ctubes.design import load_design
    from ctubes.design import tube_params as design_tube_params
    from ctubes.explorer.files import design_of, page_params, save_design
    from ctubes.explorer.resolve import resolve_design
    from ctubes.explorer.stages import WEIGHT_TERMS, stage_weights

    lamp = load_design("trefoil-lamp")
    page, base = resolve_design(lamp)
    full, _ = stage_weights(base, page.kind, page.stage)
    weights = {**full, "pointwise_fit": 2.5, "gluing_edges": 0.5}
    page = edit(page, weights=weights, max_iterations=77, sides=5, radius=0.21, theta=12.5, M=151,
                        apex_mode="constant", apex_value=1.02, symmetry="rotation", symmetry_order=3)
    saved = load_design(str(save_design(page, tmp_path / "page.toml", base)))
    stage = next(s for s in saved.stages if s.name == page.stage)
    assert stage.max_iterations == 77
    assert stage.weights() == {k: v for k, v in weights.items() if v > 0}
    assert saved == design_of(page, base)
    assert (saved.generatrix.sides, saved.generatrix.circumradius, saved.generatrix.theta) == (5, 0.21, 12.5)
    assert (saved.directrix.M, saved.tube.apex, saved.symmetry.order) == (151, 1.02, 3)
    # the file rebuilds the page's variables exactly (the one Design -> TubeParams conversion)
    assert design_tube_params(saved) == page_params(page)
    again, _ = resolve_design(saved)
    assert again.max_iterations == 77 and again.stage == page.stage
    assert {t: w for t, w in stage_weights(saved, again.kind, again.stage)[0].items() if w} == \
        {t: w for t, w in weights.items() if w and t in WEIGHT_TERMS}


def test_a_tube_from_the_core_shows_itself_in_jupyter_without_the_package_root_api():
    # A fresh process that never touches ctubes.<name>: the display must not depend on a first use of the root.
    code = ("from ctubes.core.tube import build_tube; from ctubes.core.curves import sample_curve;"
            "from ctubes.core.generatrix import regular_polygon;"
            "t = build_tube(sample_curve('trefoil', 80), 0.2 * regular_polygon(4));"
            "print(t._repr_html_()[:60])")
    shown = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert shown.startswith("<iframe srcdoc=")


def test_page_latency_is_matched_with_the_update_the_input_caused():
    """Inputs faster than the page's frames: the first upload after an input can carry an earlier input's update.

    Page clock (ms since timeOrigin = 0): inputs at 0 and 30; the server received them at 2 and 32 and flushed
    at 8 and 38; the batches reached the page at 9 and 40; strip uploads at 35 (the first update's) and 90.
    """
    from ctubes.explorer import probe

    M = 4
    record = {"timeOrigin": 0.0, "inputs": [0.0, 30.0], "batches": [9.0, 40.0],
              "uploads": [[35.0, probe.strip_bytes(M), 37.0], [90.0, probe.strip_bytes(M), 92.0],
                          [50.0, 12, 51.0]],  # not a strip's size: some other buffer
              "frames": []}
    sent, received = [0.008, 0.038], [0.002, 0.032]
    causal = probe.latencies(record, M, sent, received)
    assert [r.to_upload for r in causal] == [35.0, 60.0]
    assert [r.to_server_sent for r in causal] == [8.0, 8.0] and [r.to_page for r in causal] == [1.0, 2.0]
    # Matched with the first upload after it, the second input would reach the GPU in 5 ms, before its update
    # was even flushed.
    assert [r.to_upload for r in probe.latencies(record, M, sent)] == [35.0, 5.0]
    # No update received after an input: the input is dropped.
    assert [r.to_upload for r in probe.latencies(record, M, sent[:1], received[:1])] == [35.0]
    assert probe.server_times([]) == ([], [])
