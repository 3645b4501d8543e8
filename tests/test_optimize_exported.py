"""The compiled objective kept across processes (ctubes.optimize.exported)."""

from __future__ import annotations

import pickle
import shutil

import jax
import numpy as np
import pytest
from jax.experimental import serialize_executable

from ctubes import regular_polygon
from ctubes.optimize import Problem, Stage, Term, TubeParams
from ctubes.optimize import exported as exported_module
from ctubes.optimize import objective as objective_module


def _problem() -> Problem:
    p = TubeParams.from_curve("trefoil", 8, 41, regular_polygon(3, 0.3))
    return Problem(p, Stage("fit", ["control_points"], terms=[Term("target_fit"), Term("closure", 10.0)]))


def _fresh_process(monkeypatch):
    """Nothing compiled in memory, as in a new process."""
    monkeypatch.setattr(objective_module, "_EXECUTABLES", type(objective_module._EXECUTABLES)())


def _no(what):
    def fail(*a, **k):
        raise AssertionError(what)
    return fail


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    """The cache folder after one process compiled the problem: ``(folder, x, (J, g, values))``."""
    folder = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CTUBES_CACHE_DIR", str(folder))
        _fresh_process(mp)
        p = _problem()
        x = p.x0 + 0.01 * np.random.default_rng(0).normal(size=p.x0.size)
        result = p.value_and_grad(x)
    return folder, x, result


@pytest.fixture
def cache(first_run, tmp_path, monkeypatch):
    """A copy of the first run's cache folder, used by a new process."""
    folder, x, result = first_run
    shutil.copytree(folder, tmp_path / "cache")
    monkeypatch.setenv("CTUBES_CACHE_DIR", str(tmp_path / "cache"))
    _fresh_process(monkeypatch)
    return tmp_path / "cache" / "exported", x, result


def test_the_first_process_saves_the_lowered_program_and_the_executable(cache):
    folder, _, _ = cache
    (ref,) = folder.glob("*.ref")
    assert len(list(folder.glob("*.jaxexport"))) == 1 and ref.stem == next(folder.glob("*.jaxexport")).stem
    assert (folder / ref.read_text()).suffix == ".xla" and (folder / ref.read_text()).is_file()


def test_a_second_process_runs_the_saved_executable_without_tracing_or_lowering(cache, monkeypatch):
    _, x, (J0, g0, v0) = cache
    monkeypatch.setattr(exported_module, "_exported", _no("the lowered program was read or lowered again"))
    J1, g1, v1 = _problem().value_and_grad(x)
    assert J1 == J0 and np.array_equal(g1, g0) and np.array_equal(v1, v0)


def test_after_an_edit_of_the_source_the_program_finds_its_executable_again(cache, monkeypatch):
    """A new source digest names another structure file; the program is the same, and so is its executable."""
    folder, x, (J0, g0, _) = cache
    monkeypatch.setattr(exported_module, "_source_digest", lambda: "edited")
    monkeypatch.setattr(exported_module.jax.stages.Lowered, "compile", _no("compiled again"))
    J1, g1, _ = _problem().value_and_grad(x)
    assert J1 == J0 and np.array_equal(g1, g0)
    assert len(list(folder.glob("*.jaxexport"))) == len(list(folder.glob("*.ref"))) == 2


def test_a_damaged_export_file_is_replaced(cache, monkeypatch):
    folder, x, (J0, _, _) = cache
    (path,) = folder.glob("*.jaxexport")
    path.write_bytes(b"not an exported program")
    for ref in folder.glob("*.ref"):
        ref.unlink()  # else the saved executable is used and the lowered program is not read
    assert _problem().value_and_grad(x)[0] == pytest.approx(J0, rel=1e-15)
    assert path.read_bytes() != b"not an exported program"


def test_an_executable_that_does_not_read_back_or_run_or_fit_is_refused(cache, monkeypatch):
    folder, _, _ = cache
    (path,) = folder.glob("*.xla")
    p = _problem()
    args = (p.x0, p.consts, p.host_data(p.x0))
    assert exported_module._load_executable(path, args) is not None
    assert exported_module._load_executable(path, (np.r_[p.x0, 0.0], *args[1:])) is None  # another shape
    assert exported_module._load_executable(folder / "missing.xla", args) is None
    good = serialize_executable.deserialize_and_load(*pickle.loads(path.read_bytes()))

    class Broken:  # reads back but fails when run, as one serialized again after a persistent-cache read
        args_info = good.args_info

        def __call__(self, *a):
            raise RuntimeError("NOT_FOUND: Function fusion not found")

    monkeypatch.setattr(serialize_executable, "deserialize_and_load", lambda *a, **k: Broken())
    assert exported_module._load_executable(path, args) is None
    path.write_bytes(b"not an executable")
    assert exported_module._load_executable(path, args) is None


@pytest.mark.slow  # two compiles
def test_a_damaged_executable_is_compiled_again_and_replaced(cache):
    folder, x, (J0, _, _) = cache
    (path,) = folder.glob("*.xla")
    path.write_bytes(b"not an executable")
    assert _problem().value_and_grad(x)[0] == pytest.approx(J0, rel=1e-15)
    # XLA's persistent cache has the program, but an executable read from it cannot be saved again: the one
    # saved comes from a second, real compile
    p = _problem()
    assert exported_module._load_executable(path, (p.x0, p.consts, p.host_data(p.x0))) is not None


def test_the_names_change_with_the_structure_the_program_and_the_xla_flags(monkeypatch):
    a, b = exported_module._file_name(("a", 1)), exported_module._file_name(("a", 2))
    assert a != b and a.endswith(".jaxexport")
    exp = jax.export.export(jax.jit(lambda x: 2 * x))(np.ones(3))
    xla = exported_module._executable_name(exp)
    assert xla.endswith(".xla") and xla == exported_module._executable_name(exp)
    assert exported_module._executable_name(jax.export.export(jax.jit(lambda x: 3 * x))(np.ones(3))) != xla
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=true")
    exported_module._machine.cache_clear()
    try:
        assert exported_module._executable_name(exp) != xla
    finally:
        exported_module._machine.cache_clear()


@pytest.mark.slow  # three programs compiled; the default run checks the split against the dense distance matrix
def test_host_terms_in_a_second_program_give_the_same_numbers(monkeypatch):
    """With the target fit's closest points from the host, the other terms run in a program dispatched first
    (overlapping the k-d tree queries): same value, gradient and term values as one program
    (tests/test_optimize_terms.py compares the split with the dense distance matrix in one program)."""
    from ctubes.optimize import chamfer_distance

    monkeypatch.setattr(chamfer_distance, "DENSE_CHAMFER_MAX", 0)
    monkeypatch.setattr(objective_module, "_EXECUTABLES", type(objective_module._EXECUTABLES)())
    monkeypatch.setenv("CTUBES_CACHE_DIR", "off")
    split = _problem()
    x = split.x0 + 0.01 * np.random.default_rng(5).normal(size=split.x0.size)
    J, g, values = split.value_and_grad(x)
    assert split._main is not None and split.term_names[0] == "target_fit"
    monkeypatch.setattr(objective_module.Problem, "_split_terms", lambda self: None)
    monkeypatch.setattr(objective_module, "_EXECUTABLES", type(objective_module._EXECUTABLES)())
    one = _problem()
    J1, g1, values1 = one.value_and_grad(x)
    assert one._main is None
    assert J == pytest.approx(J1, rel=1e-13) and J > 0
    np.testing.assert_allclose(values, values1, rtol=1e-13, atol=0)
    np.testing.assert_allclose(g, g1, rtol=1e-12, atol=1e-14 * np.abs(g1).max())
