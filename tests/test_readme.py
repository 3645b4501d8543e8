"""The README's examples run as written, so the docs cannot rot."""

import re
from pathlib import Path

import pytest

from ctubes.cli import main

README = (Path(__file__).parents[1] / "README.md").read_text()


def _blocks(lang):
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def test_python_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (code,) = _blocks("python")
    namespace = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["result"].params.tube().metrics()["defect_angle_deg"] == pytest.approx(240.0, abs=0.1)
    assert (tmp_path / "trefoil.obj").is_file()
    assert {"strips.svg", "strips.dxf", "strips.pdf"} <= {p.name for p in (tmp_path / "out").iterdir()}


def test_minimal_design_file_is_valid(tmp_path, capsys):
    (toml,) = _blocks("toml")
    path = tmp_path / "my-trefoil.toml"
    path.write_text(toml)
    assert main(["check", str(path)]) == 0
    assert "valid design 'my-trefoil'" in capsys.readouterr().out


def test_quick_start_is_two_commands():
    quick = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = [b.strip() for b in _blocks("bash") if b.strip() in quick]
    assert commands == ['pip install . && ctubes run', 'pip install -e ".[test]" && python -m pytest']
    ci = (Path(__file__).parents[1] / ".ci" / "run").read_text()
    assert commands[1] in ci
