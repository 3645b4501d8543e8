"""Rhino .3dm and glTF .glb outputs, read back with rhino3dm and trimesh."""

import json

import numpy as np
import pytest

import ctubes
from ctubes.core.spline import sampling_matrix
from ctubes.errors import InvalidInputError
from ctubes.fabrication import FabricationOptions, fabricate, plan
from ctubes.fabrication.cad import support_meshes
from ctubes.io.gltf import from_gltf_axes, write_glb
from ctubes.io.nurbs import directrix_nurbs
from ctubes.io.scene import strip_meshes
from ctubes.optimize.params import TubeParams
from ctubes.viz.palette import strip_color

rhino3dm = pytest.importorskip("rhino3dm")
trimesh = pytest.importorskip("trimesh")


@pytest.fixture(scope="module")
def trefoil():
    params = TubeParams.from_curve("trefoil", 12, 61, ctubes.regular_polygon(3, 0.3))
    return params, params.tube()


@pytest.fixture(scope="module")
def drawings(trefoil):
    _, tube = trefoil
    return plan(tube, FabricationOptions(tube_radius=15, joining="zipper", formats=()))["drawings"]


def _points(curve, t):
    return np.array([[p.X, p.Y, p.Z] for p in (curve.PointAt(float(x)) for x in t)])


def _by_layer(model):
    names = {k: layer.FullPath for k, layer in enumerate(model.Layers)}
    out = {}
    for obj in model.Objects:
        out.setdefault(names[obj.Attributes.LayerIndex], []).append(obj)
    return out


@pytest.mark.parametrize("closed, K", [(True, 3), (True, 9), (False, 2), (False, 4), (False, 11)])
def test_nurbs_form_reproduces_the_sampled_spline(closed, K):
    Q = np.random.default_rng(K).normal(size=(K, 3))
    M = 37
    curve = directrix_nurbs(Q, closed)
    assert curve.points.shape == (K + 3 if closed else K + 2, 3)
    assert np.abs(curve(np.linspace(0, 1, M)) - sampling_matrix(K, M, closed) @ Q).max() < 1e-12
    if closed:
        assert np.array_equal(curve.points[:3], curve.points[-3:])
        assert np.allclose(np.diff(curve.knots), 1.0 / K)  # uniform: Rhino's periodic form
    else:
        assert np.array_equal(curve.points[[0, -1]], Q[[0, -1]])  # clamped ends interpolate


def test_nurbs_form_refuses_too_few_control_points():
    with pytest.raises(InvalidInputError, match="control_points"):
        directrix_nurbs(np.zeros((2, 3)), closed=True)


def test_3dm_reads_back(tmp_path, trefoil, drawings):
    params, tube = trefoil
    path = tmp_path / "tube.3dm"
    metrics = tube.metrics()
    supports = support_meshes(tube.directrix, tube.vertices, 0.01, 0.02)
    counts = _write_trefoil_3dm(path, tube, params, supports, drawings, metrics)
    model = rhino3dm.File3dm.Read(str(path))
    assert model.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Millimeters
    layers = [layer.FullPath for layer in model.Layers]
    assert layers == ["directrix", "gluing curves", "strips", "supports", "strips::strip 0", "strips::strip 1",
                      "strips::strip 2", "flat", "flat::sheets", "flat::cut", "flat::score", "flat::engrave",
                      "flat::labels", "flat::score::mountain", "flat::score::valley"]
    assert counts["layers"] == len(layers)
    for s in range(3):
        assert tuple(model.Layers[layers.index(f"strips::strip {s}")].Color)[:3] == strip_color(s)
    on = _by_layer(model)
    # the directrix: one exact NURBS curve that evaluates to the sampled directrix
    (directrix,) = on["directrix"]
    curve = directrix.Geometry
    assert isinstance(curve, rhino3dm.NurbsCurve) and curve.Degree == 3 and curve.IsPeriodic
    assert (curve.Domain.T0, curve.Domain.T1) == (0.0, 1.0)
    assert np.abs(_points(curve, np.linspace(0, 1, tube.M)) - tube.directrix).max() < 1e-9
    assert len(on["gluing curves"]) == tube.N
    G = on["gluing curves"][1].Geometry
    assert G.PointCount == tube.M and np.allclose([G.Point(0).X, G.Point(0).Y, G.Point(0).Z], tube.vertices[0, 1])
    for s in range(3):
        (mesh,) = on[f"strips::strip {s}"]
        assert mesh.Attributes.Name == f"strip {s}"
        assert mesh.Geometry.Faces.QuadCount == tube.M - 1 and len(mesh.Geometry.Vertices) == 2 * tube.M
    assert [o.Attributes.Name for o in on["supports"]] == [p.name for p in supports]
    # the flat parts: exactly the plan's drawings, sheet after sheet
    assert len(on["flat::sheets"]) == len(drawings)
    cut = on["flat::cut"]
    outlines = sum(len(d.outlines) for d in drawings)
    assert sum(o.Geometry.IsClosed and isinstance(o.Geometry, rhino3dm.PolylineCurve) for o in cut) == outlines
    assert len(cut) == outlines + sum(len(d.circles) + len(d.cut_lines) for d in drawings)
    assert sum(len(d.cut_lines) for d in drawings) > 0  # zipper slits are there
    # fold lines on a child layer per kind (tests/test_fabrication_scores.py checks the counts per kind)
    assert "flat::score" not in on
    assert len(on["flat::score::mountain"]) + len(on["flat::score::valley"]) == sum(len(d.score) for d in drawings) > 0
    assert len(on["flat::engrave"]) == sum(len(d.engrave) for d in drawings)
    dots = on["flat::labels"]
    assert all(isinstance(o.Geometry, rhino3dm.TextDot) for o in dots)
    assert sorted(o.Geometry.Text for o in dots) == sorted(t.text for d in drawings for t in d.texts)
    assert counts["text_dots"] == len(dots) and counts["nurbs_curves"] == 1
    # every flat object lies in z = 0 below the tube
    bottom = tube.vertices[..., 1].min()
    for obj in cut:
        box = obj.Geometry.GetBoundingBox()
        assert box.Max.Z == box.Min.Z == 0.0 and box.Max.Y < bottom
    # user strings
    strings = model.Strings
    assert strings["ctubes.name"] == "trefoil test" and strings["ctubes.units"] == "mm"
    assert json.loads(strings["ctubes.metrics"])["strips"] == 3
    assert float(strings["ctubes.metric.max_quad_nonplanarity"]) == metrics["max_quad_nonplanarity"]


def _write_trefoil_3dm(path, tube, params, supports, drawings, metrics):
    from ctubes.io.rhino import write_3dm

    return write_3dm(path, tube, directrix_spline=(params.control_points, params.closed), supports=supports,
                     sheets=drawings, name="trefoil test", metrics=metrics, strip_colors=strip_color)


def test_3dm_scale_open_directrix_and_polyline_fallback(tmp_path):
    from ctubes.io.rhino import write_3dm

    params = TubeParams(control_points=[[0, 0, 0], [1, 0.5, 0], [2, 0, 0.5], [3, 0.2, 0]], closed=False, M=25,
                        profile=ctubes.regular_polygon(4, 0.2))
    tube = params.tube()
    write_3dm(tmp_path / "a.3dm", tube, directrix_spline=(params.control_points, False), scale=25.0)
    curve = _by_layer(rhino3dm.File3dm.Read(str(tmp_path / "a.3dm")))["directrix"][0].Geometry
    assert not curve.IsPeriodic and curve.Knots.IsClampedStart and curve.Knots.IsClampedEnd
    assert np.abs(_points(curve, np.linspace(0, 1, 25)) - 25.0 * tube.directrix).max() < 1e-9 * 25
    write_3dm(tmp_path / "b.3dm", tube)
    line = _by_layer(rhino3dm.File3dm.Read(str(tmp_path / "b.3dm")))["directrix"][0].Geometry
    assert isinstance(line, rhino3dm.PolylineCurve) and line.PointCount == 25


def test_3dm_refuses_bad_input_and_keeps_the_old_file(tmp_path, trefoil):
    from ctubes.io.rhino import write_3dm

    _, tube = trefoil
    path = tmp_path / "t.3dm"
    path.write_bytes(b"old")
    with pytest.raises(InvalidInputError, match="scale"):
        write_3dm(path, tube, scale=0.0)
    with pytest.raises(InvalidInputError, match=r"supports\[0\]"):
        write_3dm(path, tube, supports=[("bad", np.zeros((3, 2)), np.zeros((1, 3), int))])
    assert path.read_bytes() == b"old"


def test_glb_reads_back(tmp_path, trefoil):
    _, tube = trefoil
    path = tmp_path / "tube.glb"
    supports = support_meshes(tube.directrix, tube.vertices)
    counts = write_glb(path, tube, supports=supports, scale=0.05, strip_colors=strip_color, name="t")
    scene = trimesh.load(str(path), force="scene")
    names = list(scene.geometry)
    assert names == ["strip 0", "strip 1", "strip 2", *[p.name for p in supports], "directrix"]
    assert counts == {"meshes": 3 + tube.N, "materials": 3 + tube.N, "lines": 1}
    materials = {scene.geometry[n].visual.material.name for n in names[:-1]}
    assert len(materials) == 3 + tube.N
    for s, part in enumerate(strip_meshes(tube)):
        mesh = scene.geometry[f"strip {s}"]
        # float32 in the file, y up
        assert np.abs(from_gltf_axes(mesh.vertices) - 0.05 * part.points).max() < 1e-6
        assert len(mesh.faces) == 2 * (tube.M - 1)
        assert tuple(mesh.visual.material.baseColorFactor[:3]) == strip_color(s)
    line = scene.geometry["directrix"]
    assert isinstance(line, trimesh.path.Path3D)
    assert np.abs(from_gltf_axes(line.vertices) - 0.05 * np.repeat(tube.directrix, 2, axis=0)[1:-1]).max() < 1e-6


def test_fabricate_writes_both_only_when_asked(tmp_path, trefoil):
    params, tube = trefoil
    res = fabricate(tube, FabricationOptions(tube_radius=15, formats=("3dm", "glb")), tmp_path,
                    directrix_splines=[(params.control_points, params.closed)], name="x")
    assert sorted(res.files) == ["3dm", "glb"] and all(p.is_file() for p in res.files.values())
    model = rhino3dm.File3dm.Read(str(res.files["3dm"]))
    assert model.Strings["ctubes.name"] == "x"
    curve = _by_layer(model)["directrix"][0].Geometry
    mm = res.scale  # units = mm: the tube at its built size
    assert np.abs(_points(curve, np.linspace(0, 1, tube.M)) - mm * tube.directrix).max() < 1e-9 * mm
    names = [o.Attributes.Name for o in _by_layer(model)["supports"]]
    assert names == [f"support {i}" for i in range(tube.N)] + ["edge beams", "axis beams"]
    default = fabricate(tube, FabricationOptions(tube_radius=15, formats=FabricationOptions().formats),
                        tmp_path / "d")
    assert not {"3dm", "glb"} & set(default.files)


def test_unknown_or_unavailable_format_is_named(monkeypatch):
    with pytest.raises(InvalidInputError, match="fabrication.formats"):
        FabricationOptions(formats=("3dmx",))
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "rhino3dm" else real(name, *a))
    with pytest.raises(InvalidInputError, match=r"rhino3dm.*ctubes\[rhino\]"):
        FabricationOptions(formats=("svg", "3dm"))
    FabricationOptions(formats=("svg", "glb"))  # glb needs no extra


def test_ctubes_run_and_export_write_both(tmp_path):
    """The acceptance of issue 14: `ctubes run trefoil-lamp --set 'fabrication.formats=[...,"3dm","glb"]'`."""
    from ctubes.cli import main

    out = tmp_path / "run"
    assert main(["run", "trefoil-lamp", "--out", str(out), "--quiet", "--set",
                 'fabrication.formats=["svg","3dm","glb"]']) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["files"]["3dm"] == "tube.3dm" and result["files"]["glb"] == "tube.glb"
    model = rhino3dm.File3dm.Read(str(out / "tube.3dm"))
    assert model.Strings["ctubes.name"] == "trefoil-lamp"
    assert float(model.Strings["ctubes.metric.closure_error"]) == result["closure_error"]
    params = TubeParams.from_dict(result["params"])
    curve = _by_layer(model)["directrix"][0].Geometry
    scale = result["fabrication"]["scale"]
    assert np.abs(_points(curve, np.linspace(0, 1, params.M)) - scale * params.directrix()).max() < 1e-9 * scale
    assert len(trimesh.load(str(out / "tube.glb"), force="scene").geometry) >= result["strips"] + 1
    again = tmp_path / "export"
    assert main(["export", str(out), "--out", str(again), "--quiet", "--set", 'fabrication.formats=["glb"]']) == 0
    assert (again / "tube.glb").is_file() and not (again / "tube.3dm").exists()
