"""Explorer with the other single-tube kinds: line-network generatrices (Fig. 20), double cone-nets (Appendix D),
and tube networks (Fig. 21), which it refuses. Server side, no browser."""

from __future__ import annotations

import re

import numpy as np
import pytest

from ctubes.design import load_design, tube_params
from ctubes.explorer.design import TubeNetworkDesignError
from ctubes.explorer.edits import with_max_iterations, with_sides
from ctubes.explorer.live_metrics import live_metrics
from ctubes.explorer.pipeline import build
from ctubes.explorer.resolve import resolve_design
from ctubes.runs import features


def _main_tube(source):
    design = load_design(str(source))
    return features.main_tube(design, tube_params(design))


def _page_vertices(server) -> list[np.ndarray]:
    return [np.asarray(h.vertices, dtype=float) for h in server._strip_handles]


def _strip_rulings(tube) -> list[np.ndarray]:
    """Per-strip (2M, 3) arrays, rows as the page's buffers: rung j is (G[j, u], G[j, v])."""
    return [s.reshape(-1, 3) for s in tube.strips()]


# -- line networks (Fig. 20) ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def beam(tmp_path_factory):
    from ctubes.explorer import start

    server = start("fig20-hollow-beam", out_dir=tmp_path_factory.mktemp("beam"))
    yield server
    server.stop()


def test_beam_page_draws_one_double_sided_mesh_per_graph_edge(beam):
    ref = _main_tube("fig20-hollow-beam")
    assert beam.state.page.kind == "line_network" and len(beam.state.page.edges) == 12
    assert np.abs(beam.state.tube.vertices - ref.vertices).max() < 1e-12
    drawn = _page_vertices(beam)
    assert len(drawn) == 12 == ref.num_strips
    for page, strip in zip(drawn, _strip_rulings(ref), strict=True):
        assert np.allclose(page, strip, atol=1e-6 * np.abs(strip).max())
    assert beam._topology[2] == "double"  # open surfaces: both sides visible


def test_beam_drag_updates_buffers_in_place_and_follows_the_network(beam):
    handles = list(beam._strip_handles)
    Q0 = beam.state.page.control_points.copy()
    for dz in (0.05, 0.1):
        beam.drag_to(3, Q0[3] + [0.0, 0.0, dz])
    assert beam._strip_handles == handles  # same topology: nodes kept, buffers replaced
    tube = beam.state.tube
    assert tube.edges.shape == (12, 2)
    for page, strip in zip(_page_vertices(beam), _strip_rulings(tube), strict=True):
        assert np.allclose(page, strip, atol=1e-5)
    beam.state.commit_preview()
    assert beam.state.undo() and np.array_equal(beam.state.page.control_points, Q0)


def test_beam_sides_rebuild_the_preset_and_never_make_a_polygon(beam):
    assert not beam.sides.disabled and beam.sides.value == 4
    assert beam.state.apply(lambda d: with_sides(d, 6))
    d, tube = beam.state.page, beam.state.tube
    assert d.kind == "line_network" and d.N == 12 and len(d.edges) == 18 and len(beam._strip_handles) == 18
    assert int(tube.degrees().max()) == 3 and tube.metrics()["max_quad_nonplanarity"] < 1e-10
    assert not beam.state.apply(lambda d: with_sides(d, 2))  # a hollow beam needs 3 sides
    assert "sides" in beam.state.error and beam.state.page.N == 12
    assert beam.state.undo() and beam.state.page.N == 8


def test_beam_metrics_use_the_graph(beam):
    metrics = {m.name: m for m in live_metrics(beam.state.tube, exact=True)}
    assert metrics["defect_angle"].text == "n/a"
    assert metrics["max_strips_per_gluing_curve"].value == 3
    assert metrics["planarity"].ok and metrics["planarity"].value < 1e-10
    assert metrics["self_intersections"].value == 0
    assert beam.wait_idle(30)
    assert 'data-metric="max_strips_per_gluing_curve"' in beam.metrics_html.content


def test_beam_flat_view_unrolls_every_graph_edge(beam):
    from ctubes.explorer.flat import unrolled_strips

    tube = beam.state.tube
    flat = unrolled_strips(tube.vertices, False, tube.edges)
    assert len(flat) == 12
    for (a2, b2), strip in zip(flat, tube.strips(), strict=True):
        # the unrolling keeps every ruling's length
        assert np.allclose(np.linalg.norm(b2 - a2, axis=1), np.linalg.norm(strip[:, 1] - strip[:, 0], axis=1),
                           atol=1e-9)


def test_beam_save_rebuilds_the_same_network(beam, tmp_path):
    assert beam.state.apply(radius=0.3)
    beam.drag_to(5, beam.state.page.control_points[5] + [0.02, 0.0, 0.0])
    beam.state.commit_preview()
    path = beam.save(tmp_path / "beam.toml")
    assert path is not None, beam.files_html.content
    design = load_design(str(path))
    assert design.doc["generatrix"]["kind"] == "line_network"
    rebuilt = features.main_tube(design, tube_params(design))
    assert rebuilt.num_strips == 12
    assert np.abs(rebuilt.vertices - beam.state.tube.vertices).max() < 1e-12
    beam.state.undo()
    beam.state.undo()


def test_beam_export_fabricates_the_network(beam, tmp_path):
    files = beam.export(tmp_path / "fab")
    assert files, beam.files_html.content
    assert re.search(r"exported \d+ files", beam.files_html.content)
    assert beam.last_export is files
    groups = re.findall(r"^g (strip_\d+)$", files["obj"].read_text(), re.M)
    assert groups == [f"strip_{s}" for s in range(12)]  # one flat part per graph edge
    assert beam.update_sheets(), beam.sheets_html.content
    assert "of 12 strips" in beam.sheets_html.content


def test_beam_optimize_uses_only_per_vertex_terms_and_keeps_the_network(beam):
    import time

    assert 'data-kind="line_network"' in beam.feature_html.content
    assert beam.stage.value == "network-fit" and "closure" not in beam.stage.options
    assert beam.state.apply(weights={**beam.state.page.weights, "orientation": 1.0})
    assert not beam.start_optimize()  # a strip term would read the graph's vertices as a polygon
    assert "orientation&#x27; measures the strips of a polygon" in beam.optimize_html.content
    beam.state.undo()
    # as the page's box does (a value set from Python is the server's own sync, which the page's handlers skip)
    assert beam.state.apply_page(lambda page: with_max_iterations(page, 12))
    Q0 = beam.state.page.control_points.copy()
    beam.drag_to(4, Q0[4] + [0.0, 0.15, 0.0])  # away from the fitting target
    beam.state.commit_preview()
    beam.update_every.value = 1
    assert beam.start_optimize(), beam.optimize_html.content
    deadline = time.time() + 120
    while beam._opt_thread is not None and time.time() < deadline:
        time.sleep(0.1)
    assert beam.optimize_status == "max_iterations", beam.optimize_html.content
    assert "after 12 iterations" in beam.optimize_html.content
    history = beam.objective_history
    assert len(history) >= 2 and history[-1] < 0.9 * history[0]
    d, tube = beam.state.page, beam.state.tube
    assert d.kind == "line_network" and d.normal_mode == "custom" and tube.num_strips == 12
    assert len(beam._strip_handles) == 12 and tube.metrics()["max_quad_nonplanarity"] < 1e-10
    assert beam.state.undo() and beam.state.undo()
    assert np.array_equal(beam.state.page.control_points, Q0)


def test_network_without_preset_keeps_sides_off_and_round_trips(tmp_path):
    from ctubes.explorer import start

    text = (
        '[design]\nname = "tee"\n[directrix]\ncurve = "helix"\nK = 8\nM = 40\n'
        '[generatrix]\nkind = "line_network"\npoints = [[0.2, 0.0], [-0.1, 0.15], [-0.1, -0.15], [0.0, 0.0]]\n'
        'edges = [[0, 3], [1, 3], [2, 3], [0, 1]]\n')
    src = tmp_path / "tee.toml"
    src.write_text(text)
    with start(str(src), out_dir=tmp_path) as server:
        assert server.sides.disabled and len(server._strip_handles) == 4
        assert not server.state.apply(lambda d: with_sides(d, 5)) and "points and edges" in server.state.error
        assert server.state.apply(theta=20.0)
        path = server.save(tmp_path / "tee-saved.toml")
        assert path is not None, server.files_html.content
        rebuilt = _main_tube(path)
        assert rebuilt.edges.tolist() == [[0, 3], [1, 3], [2, 3], [0, 1]]
        assert np.abs(rebuilt.vertices - server.state.tube.vertices).max() < 1e-12


def test_snapshot_draws_the_graph_strips(tmp_path):
    import json

    from ctubes.viz.snapshot import snapshot_html

    design, _ = resolve_design("fig20-hollow-beam")
    html = snapshot_html(build(design).tube)
    data = json.loads(re.search(r'id="ctubes-data">(.*?)</script>', html).group(1))
    assert data["edges"] == np.asarray(design.edges).tolist() and "12 developable strips" in html


# -- double cone-nets (Appendix D) ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def cone(tmp_path_factory):
    from ctubes.explorer import start

    server = start("double-cone-net", out_dir=tmp_path_factory.mktemp("cone"))
    yield server
    server.stop()


def _assert_conical(tube, apices):
    from ctubes.variants.conenets import ruling_concurrency, support_apex_residual

    assert ruling_concurrency(tube.vertices, tube.closed_generatrix).max() < 1e-9
    assert support_apex_residual(tube.vertices, tube.directrix, apices).max() < 1e-9


def test_cone_net_page_shows_the_run_vertices_and_is_conical(cone):
    ref = _main_tube("double-cone-net")
    tube = cone.state.tube
    assert cone.state.page.kind == "cone_net"
    assert np.abs(tube.vertices - ref.vertices).max() < 1e-12
    assert len(cone._strip_handles) == ref.num_strips == 4
    _assert_conical(tube, cone.state.page.cone_apices)
    metrics = {m.name: m for m in live_metrics(tube)}
    assert metrics["cone_rulings"].ok and metrics["planarity"].ok


def test_cone_net_drag_and_radius_rebuild_the_cone_net(cone):
    Q0 = cone.state.page.control_points.copy()
    cone.drag_to(4, Q0[4] + [0.1, -0.05, 0.05])
    cone.state.commit_preview()
    assert cone.state.apply(radius=0.3, apex_mode="constant", apex_value=0.9)
    tube, d = cone.state.tube, cone.state.page
    assert np.isclose(np.abs(d.cone_net_lengths()).mean(), 0.3)
    _assert_conical(tube, d.cone_apices)
    # an independent build with the core function on the page's directrix
    from ctubes.variants.conenets import double_cone_net

    V = double_cone_net(d.directrix(), d.cone_apices, d.cone_net_lengths(), d.apex_values())
    assert np.abs(V - tube.vertices).max() < 1e-12


def test_cone_net_controls_that_do_not_apply_are_off(cone):
    assert cone.sides.disabled and cone.theta.disabled and cone.normal_mode.disabled
    assert cone.optimize_button.disabled and not cone.start_optimize()
    assert "cone-net" in cone.optimize_html.content and 'data-kind="cone_net"' in cone.feature_html.content
    assert not cone.state.apply(lambda d: with_sides(d, 5)) and "apex" in cone.state.error


def test_cone_net_save_round_trips_the_cone_net_table(cone, tmp_path):
    path = cone.save(tmp_path / "cone.toml")
    assert path is not None, cone.files_html.content
    design = load_design(str(path))
    c = design.doc["cone_net"]
    assert len(c["apices"]) == 4 and np.allclose(c["lengths"], cone.state.page.cone_net_lengths(), atol=0)
    rebuilt = features.main_tube(design, tube_params(design))
    assert np.abs(rebuilt.vertices - cone.state.tube.vertices).max() < 1e-12
    again, _ = resolve_design(str(path))
    assert again.kind == "cone_net" and np.abs(build(again).tube.vertices - rebuilt.vertices).max() < 1e-12


# -- tube networks (Fig. 21) ---------------------------------------------------------------------------
def test_tube_networks_are_refused_with_what_to_do_instead(capsys):
    from ctubes.explorer.__main__ import main

    with pytest.raises(TubeNetworkDesignError, match=r"edits single tubes.*ctubes run fig21-network"):
        resolve_design("fig21-network")
    assert main(["fig21-network"]) == 2
    err = capsys.readouterr().err
    assert "explorer edits single tubes" in err and "`ctubes run fig21-network`" in err
    assert "directrix" not in err


def test_a_tube_network_can_still_be_looked_at_as_a_snapshot(tmp_path, capsys):
    import json

    from ctubes.explorer.__main__ import main

    path = tmp_path / "net.html"
    assert main(["fig21-network", "--snapshot", str(path)]) == 0
    data = json.loads(re.search(r'id="ctubes-data">(.*?)</script>', path.read_text(), re.S).group(1))
    quads = np.reshape(data["quads"], (-1, 5))
    assert (quads[:, 4] >= 0).sum() == 16 * 4 * (15 - 1)  # 16 tubes of 4 strips, M = 15
    assert (quads[:, 4] < 0).sum() > 0  # and the connectors, in grey
    assert "16 tubes, 64 developable strips" in path.read_text()
