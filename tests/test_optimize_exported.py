"""The compiled objective kept across processes (ctubes.optimize.exported)."""

from __future__ import annotations

import numpy as np
import pytest

from ctubes import regular_polygon
from ctubes.optimize import Problem, Stage, Term, TubeParams
from ctubes.optimize import exported as exported_module
from ctubes.optimize import objective as objective_module


def _problem() -> Problem:
    p = TubeParams.from_curve("trefoil", 8, 41, regular_polygon(3, 0.3))
    return Problem(p, Stage("fit", ["control_points"], terms=[Term("target_fit"), Term("closure", 10.0)]))


def test_a_second_process_reads_the_exported_objective_instead_of_tracing(tmp_path, monkeypatch):
    monkeypatch.setenv("CTUBES_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(objective_module, "_EXECUTABLES", type(objective_module._EXECUTABLES)())
    first = _problem()
    x = first.x0 + 0.01 * np.random.default_rng(0).normal(size=first.x0.size)
    J0, g0, v0 = first.value_and_grad(x)
    files = list((tmp_path / "exported").glob("*.jaxexport"))
    assert len(files) == 1
    # a new process: nothing in memory, and tracing would fail
    monkeypatch.setattr(objective_module, "_EXECUTABLES", type(objective_module._EXECUTABLES)())

    def no_trace(*a, **k):
        raise AssertionError("traced again")

    monkeypatch.setattr(exported_module.export, "export", no_trace)
    J1, g1, v1 = _problem().value_and_grad(x)
    assert J1 == J0 and np.array_equal(g1, g0) and np.array_equal(v1, v0)


def test_a_damaged_export_file_is_replaced(tmp_path, monkeypatch):
    monkeypatch.setenv("CTUBES_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(objective_module, "_EXECUTABLES", type(objective_module._EXECUTABLES)())
    J0 = _problem().value_and_grad(_problem().x0)[0]
    (path,) = (tmp_path / "exported").glob("*.jaxexport")
    path.write_bytes(b"not an exported program")
    monkeypatch.setattr(objective_module, "_EXECUTABLES", type(objective_module._EXECUTABLES)())
    assert _problem().value_and_grad(_problem().x0)[0] == pytest.approx(J0, rel=1e-15)
    assert path.read_bytes() != b"not an exported program"


def test_the_file_name_changes_with_the_structure():
    a, b = exported_module._file_name(("a", 1)), exported_module._file_name(("a", 2))
    assert a != b and a.endswith(".jaxexport")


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
