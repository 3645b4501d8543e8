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
