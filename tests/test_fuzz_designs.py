"""Bad design files and ``--set`` overrides are refused with exit 2, no traceback and the key path (issue #16).

A property test (hypothesis) puts a wrong value into every key of the schema through ``--set`` (and so
through the same loader as a file), plus the kinds of input the issue's fuzzer found: the file itself,
numbers, curve files, ``[state]``, stage arguments, messages that blamed the wrong key. Symmetry is
checked from the command line on a (2, 5) and a (3, 7) torus knot and a trefoil, each with its own
order and a wrong one.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ctubes.cli import main
from ctubes.design.schema import LIMITS, SCHEMA, walk


def cli(*args) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return code, out.getvalue(), err.getvalue()


def refused(code: int, err: str, *keys: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    assert any(k in err for k in keys), (keys, err)


# -- every key of the schema, a value of the wrong kind -----------------------------------------------------------

def _set_path(path: str) -> str:
    """``stages[].terms[].name`` -> ``stages.0.terms.0.name`` (the --set form)."""
    return path.replace("[]", ".0")


def _message_path(path: str) -> str:
    return path.replace("[]", "[0]")


KEYS = [(p, k) for p, k in walk(SCHEMA) if k.kind not in ("any",) and p != "state"
        and not p.startswith(("stages[].terms[].args", "cone_net", "second_directrix"))]

WRONG = {
    "string": [st.integers(-5, 5).map(str), st.just("[1, 2]"), st.just('"a\\u0000b"')],
    "boolean": [st.just("3"), st.just('"yes"'), st.just("[true]")],
    "choice": [st.just('"zzz-not-a-choice"'), st.just("1")],
    "integer": [st.just("1.5"), st.just('"ten"'), st.just("10" * 201), st.just("nan"), st.just("true")],
    "float": [st.just('"one"'), st.just("nan"), st.just("inf"), st.just("-inf"), st.just("[1.0]"),
              st.just("1" + "0" * 400)],
    "float-or-list": [st.just('"x"'), st.just("[nan]")],
    "strings": [st.just("3"), st.just("[1, 2]"), st.just('"x"')],
    "integers": [st.just("[1.5]"), st.just('"x"'), st.just("[100000000]")],
    "floats": [st.just('"x"'), st.just("[nan, 0, 0]"), st.just('[1, "a", 2]'), st.just("[1e999]")],
    "array": [st.just('"x"'), st.just("[[nan, 0, 0]]"), st.just('[["a"]]'), st.just("3")],
    "table": [st.just("3"), st.just('"x"'), st.just("[1]")],
    "tables": [st.just("3"), st.just("[1, 2]")],
    "free-table": [st.just("3"), st.just('"x"')],
}


@st.composite
def wrong_override(draw):
    path, key = draw(st.sampled_from(KEYS))
    value = draw(st.one_of(*WRONG[key.kind]))
    if key.kind == "integer" and key.maximum is not None and draw(st.booleans()):
        value = str(int(key.maximum) + draw(st.integers(1, 10**6)))
    if key.kind in ("integer", "float") and key.minimum is not None and draw(st.booleans()):
        value = repr(key.minimum - draw(st.integers(1, 10)))
    return path, value


@settings(max_examples=340, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(wrong_override())
def test_a_wrong_value_in_any_key_is_refused_with_its_path(case):
    path, value = case
    code, _, err = cli("check", "trefoil-lamp", "--quiet", "--set", f"{_set_path(path)}={value}")
    # a table key given a scalar, or a child of an optional table, is reported at that key
    refused(code, err, _message_path(path), _message_path(path).rpartition(".")[0] or path)


# -- the kinds the issue lists --------------------------------------------------------------------------------------

KIND_CASES = {
    # numbers and sizes, checked before anything is allocated
    "M too large for a float": (["directrix.M=1" + "0" * 400], "directrix.M"),
    "M exhausts memory": ([f"directrix.M={LIMITS['M'] * 1000}"], "directrix.M"),
    "sides exhausts memory": (["generatrix.sides=1000000"], "generatrix.sides"),
    "smooth.M": (["smooth.M=1000000"], "smooth.M"),
    "smooth.samples": (["smooth.samples=100000000"], "smooth.samples"),
    "hole spacing": (["fabrication.hole_spacing=0.001"], "fabrication.hole_spacing"),
    "kerf": (["fabrication.kerf=1e6"], "fabrication.kerf"),
    "target length": (["units.target_length=1e300"], "units.target_length"),
    "html cut colour": (['fabrication.cut_color="<b>red</b>"'], "fabrication.cut_color"),
    "scale overflows": (["directrix.scale=1e300"], "directrix.scale"),
    "NaN offset": (["directrix.offset=[nan, 0, 0]"], "directrix.offset"),
    "NUL in name": (['design.name="a\\u0000b"'], "design.name"),
    # --set through a value
    "set through a scalar": (["directrix.M.foo=1"], "directrix.M.foo"),
    "set an empty path": (["directrix..M=1"], "directrix..M"),
    # [state]
    "state points as a table": (["state.control_points={a = 1}"], "state.control_points"),
    "state apex a string": (['state.apex="x"'], "state.apex"),
    "state apex all zero": ([f"state.apex={[0.0] * 199}"], "state.apex"),
    "state scale zero": (["state.scale=0"], "state.scale"),
    # the initial tube
    "apex 0": (["tube.apex=0"], "tube.apex"),
    "repeated profile vertex": (['generatrix.kind="polygon"', "generatrix.points=[[0, 0], [1, 0], [1, 0], [0, 1]]"],
                                "generatrix.points"),
    # stage arguments that run used to fail on with exit 3
    "l_min -1": (['stages.0.terms.0.name="gluing_edges"', "stages.0.terms.0.args={l_min = -1}"],
                 "stages[0].terms[0].args.l_min"),
    "l_min nan": (['stages.0.terms.0.name="gluing_edges"', "stages.0.terms.0.args={l_min = nan}"],
                  "stages[0].terms[0].args.l_min"),
    "repulsion distance 0": (['stages.0.terms.0.name="self_repulsion"', "stages.0.terms.0.args={distance = 0}"],
                             "stages[0].terms[0].args.distance"),
    "tangency strip 99": (['stages.0.terms.0.name="tangency"', "stages.0.terms.0.args={pairs = [[[99, 0], [0, 50]]]}"],
                          "stages[0].terms[0]"),
    "tangency j 1e6": (['stages.0.terms.0.name="tangency"',
                        "stages.0.terms.0.args={pairs = [[[0, 1000000], [0, 50]]]}"], "stages[0].terms[0]"),
    "orientation quads": (['stages.0.terms.0.name="orientation"',
                           "stages.0.terms.0.args={quads = [1000000], directions = [0, 0, 1]}"], "stages[0].terms[0]"),
    "end_match index": (['stages.0.terms.0.name="end_match"', "stages.0.terms.0.args={index = 1000000}"],
                        "stages[0].terms[0]"),
    "target empty": (["stages.0.terms.0.args={target = []}"], "stages[0].terms[0].args.target"),
    "target 2-D": (["stages.0.terms.0.args={target = [[0, 0], [1, 1]]}"], "stages[0].terms[0].args.target"),
    "target one point": (["stages.0.terms.0.args={target = [1, 2, 3]}"], "stages[0].terms[0].args.target"),
    "scale alone": (['stages.0.variables=["scale"]'], "stages[0].variables"),
    "rotation on an open curve": (['directrix.curve="helix"', "directrix.params={}"], "symmetry"),
    "surface mesh missing": (['stages.0.terms.0.name="surface"', 'stages.0.terms.0.args={mesh = "nope.obj"}'],
                             "stages[0].terms[0].args.mesh"),
    "surface mesh a folder": (['stages.0.terms.0.name="surface"', 'stages.0.terms.0.args={mesh = "/tmp"}'],
                              "stages[0].terms[0].args.mesh"),
    "surface mesh a device": (['stages.0.terms.0.name="surface"', 'stages.0.terms.0.args={mesh = "/dev/zero"}'],
                              "stages[0].terms[0].args.mesh"),
}


@pytest.mark.parametrize("sets, key", KIND_CASES.values(), ids=list(KIND_CASES))
def test_each_kind_of_bad_input_is_refused_by_check_and_run(sets, key, tmp_path):
    args = [a for s in sets for a in ("--set", s)]
    refused(*cli("check", "trefoil-lamp", "--quiet", *args)[::2], key)
    out = tmp_path / "run"
    code, _, err = cli("run", "trefoil-lamp", "--quiet", "--out", str(out), "--max-iterations", "1", *args)
    refused(code, err, key)
    assert not (out / "result.json").exists()  # refused before any work


BAD_FILES = {
    "binary garbage": bytes(range(256)) * 4,
    "non-UTF-8 byte": b'[directrix]\ncurve = "tre\xfffoil"\n',
    "UTF-16 with a BOM": '[directrix]\ncurve = "trefoil"\n'.encode("utf-16"),
    "nested 3000 deep": b"x = " + b"[" * 3000 + b"]" * 3000 + b"\n",
    "nested tables 1500 deep": b"x = " + b"{a = " * 1500 + b"1" + b"}" * 1500 + b"\n",
    "not TOML": b"[directrix\ncurve = \n",
}


@pytest.mark.parametrize("data", BAD_FILES.values(), ids=list(BAD_FILES))
def test_a_broken_file_is_refused_naming_it(data, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_bytes(data)
    code, _, err = cli("check", str(path))
    refused(code, err, str(path))


def test_a_named_pipe_is_refused_without_reading_it(tmp_path):
    path = tmp_path / "pipe.toml"
    os.mkfifo(path)
    for command in ("check", "run"):
        code, _, err = cli(command, str(path), "--quiet")
        refused(code, err, str(path))
        assert "not a regular file" in err


def test_a_curve_file_of_strings_is_refused(tmp_path):
    np.save(tmp_path / "curve.npy", np.array([["a", "b", "c"]] * 5))
    design = tmp_path / "d.toml"
    design.write_text('[directrix]\nfile = "curve.npy"\nclosed = true\n')
    refused(*cli("check", str(design))[::2], "directrix.file")


def test_a_network_with_a_huge_K_is_refused():
    refused(*cli("check", "fig21-network", "--set", "network.K=" + "1" + "0" * 30)[::2], "network.K")


def test_a_broken_progress_file_names_the_file_and_how_to_start_again(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    (out / "progress.json").write_text("{not json")
    code, _, err = cli("run", "trefoil-lamp", "--out", str(out), "--resume", "--quiet", "--max-iterations", "1")
    refused(code, err, "progress.json")
    assert "without --resume" in err


def test_a_broken_result_file_is_refused_by_export(tmp_path):
    out = tmp_path / "r"
    assert cli("run", "trefoil-lamp", "--out", str(out), "--quiet", "--max-iterations", "1",
               "--set", "fabrication.enabled=false")[0] == 0
    (out / "result.json").write_text("\x00garbage")
    code, _, err = cli("export", str(out), "--quiet")
    refused(code, err, "result.json")


# -- symmetry from the command line: the right order is found with its step, a wrong one refused ---------------------

SYMMETRY = [
    ("torus(2,5)", ['directrix.curve="torus_knot"', "directrix.params={p = 2, q = 5}", "directrix.K=20",
                    "directrix.M=201"], 5, 2, 4),
    ("torus(3,7)", ['directrix.curve="torus_knot"', "directrix.params={p = 3, q = 7}", "directrix.K=28",
                    "directrix.M=141"], 7, None, 4),
    ("trefoil", ["directrix.K=18", "directrix.M=91"], 3, 1, 2),
]


@pytest.mark.parametrize("name, sets, order, step, wrong", SYMMETRY, ids=[c[0] for c in SYMMETRY])
def test_symmetry_is_checked_by_check_and_run(name, sets, order, step, wrong, tmp_path):
    args = [a for s in sets for a in ("--set", s)]
    code, out, err = cli("check", "trefoil-lamp", *args, "--set", f"symmetry.order={order}", "--json")
    assert code == 0, err
    info = json.loads(out)["symmetry_check"]
    assert info["order"] == order and info["mismatch"] < 1e-9 and info["distance"] < 1e-9
    if step is not None:
        assert info["step"] == step
    code, out, err = cli("check", "trefoil-lamp", *args, "--set", f"symmetry.order={order}")
    assert re.search(r"step \d+ \(a turn of [\d.]+ degrees", out), out
    for command in ("check", "run"):
        code, _, err = cli(command, "trefoil-lamp", *args, "--set", f"symmetry.order={wrong}", "--quiet",
                           "--out", str(tmp_path / name)) if command == "run" else \
            cli(command, "trefoil-lamp", *args, "--set", f"symmetry.order={wrong}", "--quiet")
        refused(code, err, "symmetry")
        assert "bounding-box diagonal" in err  # says how far off the best rotation is
    assert not (tmp_path / name / "result.json").exists()


def test_a_given_step_that_does_not_fit_is_refused():
    sets = ['directrix.curve="torus_knot"', "directrix.params={p = 2, q = 5}", "directrix.K=20", "directrix.M=201",
            "symmetry.order=5"]
    args = [a for s in sets for a in ("--set", s)]
    assert cli("check", "trefoil-lamp", *args, "--set", "symmetry.step=2", "--quiet")[0] == 0
    refused(*cli("check", "trefoil-lamp", *args, "--set", "symmetry.step=1")[::2], "symmetry")
    refused(*cli("check", "trefoil-lamp", *args, "--set", "symmetry.step=5")[::2], "symmetry.step")


def test_mirror_symmetry_is_checked_too():
    """The chair's mirror (y = 0) fits its curve; a mirror it does not have is refused before any work, whether
    the directrix is fixed (Fig. 15 optimizes normals) or free (a trefoil is chiral: no mirror maps it onto itself)."""
    code, out, err = cli("check", "fig15-rocking-chair", "--json")
    assert code == 0, err
    info = json.loads(out)["symmetry_check"]
    assert info["mismatch"] < 1e-9
    refused(*cli("check", "fig15-rocking-chair", "--set", "symmetry.plane_normal=[1.0, 0.0, 0.0]",
                 "--quiet")[::2], "symmetry")
    code, _, err = cli("check", "trefoil-lamp", "--set", 'symmetry.kind="mirror"', "--set",
                       "symmetry.plane_normal=[1.0, 0.0, 0.0]", "--quiet")
    refused(code, err, "symmetry")
    assert "mirror" in err
