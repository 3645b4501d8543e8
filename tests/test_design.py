"""Design files: validation messages, builders, lock files, the generated documentation."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ctubes.design import DesignError, gallery, load_design, lock_text, stages, tube_params
from ctubes.design.build import fabrication_options, resample_polyline
from ctubes.design.docs import DEFAULT_PATH, render
from ctubes.design.lock import toml_dumps

BASE = """
[directrix]
curve = "trefoil"
K = 18
M = 199

[generatrix]
sides = 3
circumradius = 0.3

[[stages]]
variables = ["control_points"]
[[stages.terms]]
name = "target_fit"
[[stages.terms]]
name = "closure"
weight = 10.0
"""


def write(tmp_path, text, name="d.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def problems_of(tmp_path, text):
    p = write(tmp_path, text)
    with pytest.raises(DesignError) as info:
        load_design(p)
    err = info.value
    assert str(p) in str(err)  # the message names the file
    return dict(err.problems), str(err)


def test_base_design_loads(tmp_path):
    d = load_design(write(tmp_path, BASE))
    assert d.name == "d"
    assert d.doc["directrix"]["K"] == 18
    assert d.doc["stages"][0]["max_iterations"] == 500
    assert d.doc["stages"][0]["terms"][1]["weight"] == 10.0


def test_unknown_key_did_you_mean(tmp_path):
    probs, text = problems_of(tmp_path, BASE.replace("circumradius", "circumradus"))
    assert "generatrix.circumradus" in probs
    assert "did you mean 'circumradius'" in probs["generatrix.circumradus"]


def test_unknown_top_level_table(tmp_path):
    probs, _ = problems_of(tmp_path, BASE + "\n[fabricaton]\nkerf = 0.1\n")
    assert "did you mean 'fabrication'" in probs["fabricaton"]


def test_wrong_type_names_path_and_expectation(tmp_path):
    probs, _ = problems_of(tmp_path, BASE.replace("K = 18", 'K = "eighteen"'))
    assert probs["directrix.K"] == "expected an integer, got 'eighteen'"


def test_wrong_type_in_array_of_tables(tmp_path):
    probs, _ = problems_of(tmp_path, BASE.replace("weight = 10.0", 'weight = "ten"'))
    assert probs["stages[0].terms[1].weight"] == "expected a number, got 'ten'"


def test_impossible_value(tmp_path):
    probs, _ = problems_of(tmp_path, BASE.replace("circumradius = 0.3", "circumradius = -1.0"))
    assert "expected a value > 0" in probs["generatrix.circumradius"]
    probs, _ = problems_of(tmp_path, BASE.replace("M = 199", "M = 10"))
    assert "M >= K" in probs["directrix.M"]


def test_symmetry_needs_compatible_discretization(tmp_path):
    probs, _ = problems_of(tmp_path, BASE + '\n[symmetry]\nkind = "rotation"\norder = 3\n'.replace(
        "order = 3", "order = 4"))
    assert "multiple of the symmetry order 4" in probs["directrix.M"]


def test_unknown_term_and_variable(tmp_path):
    probs, _ = problems_of(tmp_path, BASE.replace('name = "closure"', 'name = "closur"').replace(
        '"control_points"]', '"control_point"]'))
    assert "did you mean 'closure'" in probs["stages[0].terms[1].name"]
    assert "did you mean 'control_points'" in probs["stages[0].variables"]


def test_missing_required_term_argument(tmp_path):
    text = BASE + '[[stages.terms]]\nname = "self_repulsion"\n'
    probs, _ = problems_of(tmp_path, text)
    assert probs["stages[0].terms[2].args.distance"].startswith("missing required argument of 'self_repulsion'")


def test_wrong_term_argument_type_and_name(tmp_path):
    text = BASE + '[[stages.terms]]\nname = "closure_exact"\nargs = {shift = "one", shfit = 1}\n'
    probs, _ = problems_of(tmp_path, text)
    assert "expected int" in probs["stages[0].terms[2].args.shift"]
    assert "did you mean 'shift'" in probs["stages[0].terms[2].args.shfit"]


def test_missing_directrix_and_all_problems_reported(tmp_path):
    probs, text = problems_of(tmp_path, '[generatrix]\nsides = "x"\n[design]\nnmae = "a"\n')
    assert "missing required key" in probs["directrix"]
    assert "generatrix.sides" in probs and "design.nmae" in probs
    assert text.count("\n") >= 2  # one line per problem


def test_exactly_one_directrix_source(tmp_path):
    probs, _ = problems_of(tmp_path, BASE.replace('curve = "trefoil"', 'curve = "trefoil"\npoints = [[0,0,0],[1,0,0]]'))
    assert "exactly one of curve, points, file" in probs["directrix"]


def test_missing_curve_file(tmp_path):
    probs, _ = problems_of(tmp_path, BASE.replace('curve = "trefoil"', 'file = "nowhere.obj"\nclosed = true'))
    assert "does not exist" in probs["directrix.file"]


def test_unknown_curve_and_param(tmp_path):
    probs, _ = problems_of(tmp_path, BASE.replace('"trefoil"', '"trefoli"'))
    assert "did you mean 'trefoil'" in probs["directrix.curve"]
    probs, _ = problems_of(tmp_path, BASE.replace('curve = "trefoil"', 'curve = "torus_knot"\nparams = {qq = 3}'))
    assert "did you mean 'q'" in probs["directrix.params.qq"]


def test_fabrication_option_checked(tmp_path):
    probs, _ = problems_of(tmp_path, BASE + "\n[fabrication]\nmargin = 300.0\n")
    assert "margin" in " ".join(probs)
    probs, _ = problems_of(tmp_path, BASE + '\n[fabrication]\nformats = ["svg", "dxff"]\n')
    assert "did you mean 'dxf'" in probs["fabrication.formats"]


def test_invalid_toml_names_file(tmp_path):
    probs, text = problems_of(tmp_path, "[directrix\ncurve = 1")
    assert "not valid TOML" in text


def test_unknown_example_name():
    with pytest.raises(DesignError, match="did you mean 'trefoil-lamp'"):
        load_design("trefoil-lmap")


def test_overrides_and_max_iterations():
    d = load_design(gallery.DEFAULT, overrides=["generatrix.circumradius=0.25", "stages.0.max_iterations=7"])
    assert d.doc["generatrix"]["circumradius"] == 0.25
    assert d.doc["stages"][0]["max_iterations"] == 7
    d = load_design(gallery.DEFAULT, max_iterations=3)
    assert d.doc["stages"][0]["max_iterations"] == 3


def test_builders_match_core_construction():
    d = load_design(gallery.DEFAULT)
    p = tube_params(d)
    from ctubes import regular_polygon, sample_curve
    np.testing.assert_array_equal(p.control_points, sample_curve("trefoil", 18))
    np.testing.assert_allclose(p.profile, regular_polygon(3, 0.3))
    (stage,) = stages(d)
    assert stage.variables == ["control_points"]
    assert stage.symmetry is not None and stage.symmetry.order == 3
    assert [t.name for t in stage.terms] == ["target_fit", "closure"]
    opts = fabrication_options(d.doc)
    assert opts.joining == "zipper" and opts.tube_radius == 12.0


def test_lock_file_round_trip_is_exact(tmp_path):
    d = load_design(gallery.DEFAULT)
    rng = np.random.default_rng(0)
    p = tube_params(d)
    p = p.replace(control_points=p.control_points + rng.normal(scale=1e-3, size=p.control_points.shape),
                  apex=1 + rng.normal(scale=1e-2, size=p.M), theta=0.123456789012345)
    lock = write(tmp_path, lock_text(d, p), "x.lock.toml")
    d2 = load_design(lock)
    assert d2.name == "trefoil-lamp"
    p2 = tube_params(d2)
    assert p2 == p
    assert p2.tube().vertices.tobytes() == p.tube().vertices.tobytes()
    # the initial (unlocked) parameters are still those of the design
    np.testing.assert_array_equal(tube_params(d2, initial=True).control_points, tube_params(d).control_points)


@settings(max_examples=40, deadline=None)
@given(st.dictionaries(st.from_regex(r"[a-z][a-z_]{0,8}", fullmatch=True),
                       st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.integers(-10**9, 10**9),
                                 st.booleans(), st.text(max_size=12),
                                 st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=4)),
                       max_size=6))
def test_toml_writer_round_trips(table):
    doc = {"t": table}
    assert tomllib.loads(toml_dumps(doc)) == doc


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 40), st.integers(4, 30), st.booleans())
def test_resample_polyline_is_equispaced(count, P, closed):
    s = np.linspace(0, 2 * np.pi, P, endpoint=not closed)
    pts = np.c_[np.cos(s), 2 * np.sin(s), 0 * s]
    Q = resample_polyline(pts, count, closed)
    assert Q.shape == (count, 3)
    np.testing.assert_allclose(Q[0], pts[0])
    if not closed:
        np.testing.assert_allclose(Q[-1], pts[-1])
    closed_pts = np.vstack([pts, pts[:1]]) if closed else pts
    length = np.linalg.norm(np.diff(closed_pts, axis=0), axis=1).sum()
    spacing = length / (count if closed else count - 1)
    seg = np.linalg.norm(np.diff(np.vstack([Q, Q[:1]]) if closed else Q, axis=0), axis=1)
    assert seg.max() <= spacing * (1 + 1e-9)  # a chord is never longer than its arc
    # on a straight polyline the samples are exactly equispaced
    line = np.c_[np.cumsum(np.r_[0.0, np.linspace(0.5, 2.0, P - 1)]), np.zeros((P, 2))]
    Ql = resample_polyline(line, count, closed=False)
    np.testing.assert_allclose(np.diff(Ql[:, 0]), line[-1, 0] / (count - 1), rtol=1e-9)


def test_every_gallery_design_validates():
    from ctubes.design.network import is_network_design
    for name in gallery.names():
        if is_network_design(name):
            continue  # read by ctubes.network (see tests/test_gallery.py)
        d = load_design(name)
        assert d.name == name
        assert gallery.summary(name)


def test_docs_are_current():
    assert DEFAULT_PATH.read_text(encoding="utf-8") == render(), "run `python -m ctubes.design.docs`"


def test_docs_cover_every_key():
    from ctubes.design.schema import walk
    text = render()
    for path, _key in walk():
        if "." in path:
            assert f"`{path}`" in text
        else:
            assert f"## `[{path}]`" in text or f"## `[[{path}]]`" in text


NETWORK = """
[directrix]
curve = "helix"
K = 8
M = 20

[generatrix]
kind = "line_network"
points = [[0.2, 0.0], [0.0, 0.2], [-0.2, 0.0], [0.0, 0.0]]
edges = [[0, 1], [1, 2], [2, 3], [3, 0], [1, 3]]
"""


def test_line_network_generatrix_builds_graph_tube(tmp_path):
    from ctubes.runs.features import main_tube

    d = load_design(write(tmp_path, NETWORK))
    net = main_tube(d, tube_params(d))
    assert net.num_strips == 5 and net.vertices.shape == (20, 4, 3)
    assert net.degrees().tolist() == [2, 3, 2, 3]
    assert net.metrics()["max_quad_nonplanarity"] < 1e-10


@pytest.mark.parametrize("edit, key, words", [
    ('edges = [[0, 1], [1, 7]]', "generatrix.edges", "distinct indices in 0..3"),
    ('edges = [[0, 0]]', "generatrix.edges", "distinct indices"),
    ('preset = "hollow_beam"', "generatrix.preset", "either preset"),
])
def test_line_network_edges_checked(tmp_path, edit, key, words):
    text = "\n".join(line for line in NETWORK.splitlines() if not line.startswith("edges")) + "\n" + edit + "\n"
    problems, _ = problems_of(tmp_path, text)
    assert words in problems[key]


def test_hollow_beam_preset_and_edges_only_for_networks(tmp_path):
    problems, _ = problems_of(tmp_path, BASE.replace("sides = 3", 'sides = 3\nedges = [[0, 1]]'))
    assert "only valid with kind = 'line_network'" in problems["generatrix.edges"]
    beam = BASE.replace("sides = 3", 'kind = "line_network"\npreset = "hollow_beam"\nsides = 4\nouter = 0.2\n'
                        'inner = 0.3')
    problems, _ = problems_of(tmp_path, beam)
    assert "expected inner < outer" in problems["generatrix.inner"]


def test_feature_tables_checked(tmp_path):
    text = BASE + """
[folding]
lobes = 5
end = 1.5
[cone_net]
apices = [[0, 0, 1], [0, 0, 0, 1], [1, 0, 0]]
lengths = [0.1, 0.2]
[second_directrix]
offset = [0.0, 1.0]
"""
    problems, _ = problems_of(tmp_path, text)
    assert "do not split into 5 equal lobes" in problems["folding.lobes"]
    assert "below 1" in problems["folding.end"]
    assert "expected 3 values" in problems["cone_net.lengths"]
    assert "[x, y, z]" in problems["second_directrix.offset"]


def test_cone_net_design_support_patches_are_cones(tmp_path):
    from ctubes.runs.features import main_tube
    from ctubes.variants.conenets import support_apex_residual

    text = BASE.replace('curve = "trefoil"', 'curve = "helix"').replace("M = 199", "M = 40") + """
[cone_net]
apices = [[0.0, 0.0, 0.5], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.5]]
lengths = [0.25, 0.2, -0.25]
"""
    d = load_design(write(tmp_path, text))
    tube = main_tube(d, tube_params(d))
    assert tube.vertices.shape == (40, 3, 3)
    assert support_apex_residual(tube.vertices, tube.directrix, d.doc["cone_net"]["apices"]).max() < 1e-9
    assert tube.metrics()["max_quad_nonplanarity"] < 1e-10


@settings(max_examples=10, deadline=None)
@given(st.integers(3, 7), st.data())
def test_any_line_network_design_sweeps_planar_strips(n, data):
    """Whatever graph a design gives (vertices on a circle, random distinct edges), every strip is developable."""
    from ctubes.runs.features import main_tube

    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    edges = data.draw(st.lists(st.sampled_from(pairs), min_size=1, max_size=len(pairs), unique=True))
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    points = [[float(0.2 * np.cos(a)), float(0.15 * np.sin(a))] for a in angle]
    text = (NETWORK.split("[generatrix]")[0] + "[generatrix]\nkind = \"line_network\"\n"
            f"points = {points}\nedges = {[list(e) for e in edges]}\n")
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        d = load_design(write(Path(tmp), text))
    net = main_tube(d, tube_params(d))
    assert net.num_strips == len(edges)
    assert net.metrics()["max_quad_nonplanarity"] < 1e-10
    assert net.degrees().sum() == 2 * len(edges)


# -- the typed model -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", [n for n in gallery.names() if n != "fig21-network"])
def test_gallery_design_round_trips_through_to_toml(name, tmp_path):
    """load -> to_toml -> load gives an equal Design (every section, stage, term argument and [state])."""
    d = load_design(name)
    again = load_design(write(tmp_path, d.to_toml(), f"{name}.toml"))
    assert again == d
    assert again.to_toml() == d.to_toml()


def test_design_model_sections_have_the_schema_keys():
    from ctubes.design import model
    from ctubes.design.schema import SCHEMA

    tables = {k.name: k for k in SCHEMA.children}
    for key, cls in {**model.SECTIONS, **model.OPTIONAL}.items():
        if cls is model.Fabrication:
            continue
        assert {f.name for f in dataclasses.fields(cls)} == {c.name for c in tables[key].children}, key
    stage_keys = {c.name for c in tables["stages"].children}
    assert {f.name for f in dataclasses.fields(model.StageSpec)} == stage_keys
    term_keys = {c.name for c in next(c for c in tables["stages"].children if c.name == "terms").children}
    assert {f.name for f in dataclasses.fields(model.TermSpec)} == term_keys
    assert set(tables) == {*model.SECTIONS, *model.OPTIONAL, "stages", "state"}


def test_design_is_immutable_and_edits_make_copies():
    d = load_design("fig12-ctube")
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.directrix = None
    with pytest.raises(TypeError):
        d.stages[0].terms[0].args["index"] = 1
    e = d.replace_stage(0, max_iterations=77)
    assert e.stages[0].max_iterations == 77 and d.stages[0].max_iterations == 1000 and e != d
    assert e.doc["stages"][0]["max_iterations"] == 77
    assert d.replace(name="other").info.name == "other"


def test_lock_file_of_an_edited_design_keeps_every_edit(tmp_path):
    d = load_design("trefoil-lamp")
    term = dataclasses.replace(d.stages[0].terms[0], weight=2.5)
    edited = d.replace_stage(0, terms=(term, *d.stages[0].terms[1:]), max_iterations=33)
    p = tube_params(edited)
    back = load_design(write(tmp_path, lock_text(edited, p), "x.lock.toml"))
    assert back.stages == edited.stages and back.stages[0].terms[0].weight == 2.5
    assert back.replace(state=None) == edited
    np.testing.assert_array_equal(tube_params(back).control_points, p.control_points)
