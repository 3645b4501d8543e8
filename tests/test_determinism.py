"""Same input, same files: two runs of a design give byte-identical files, apart from the times in
result.json and report.html (issue #16). One run is a separate process with another hash seed."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from ctubes.cli import main
from ctubes.design import load_design
from ctubes.design.build import tube_params
from ctubes.io.mesh import read_obj_groups
from ctubes.runs.outcome import TIMING_KEYS

ARGS = ["run", "trefoil-lamp", "--max-iterations", "2", "--quiet"]
_NUMBER = re.compile(r"\d+\.\d+")


def _files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def _without_times(value):
    if isinstance(value, dict):
        return {k: _without_times(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [_without_times(v) for v in value]
    return value


def _same_report(a: str, b: str) -> None:
    """The reports differ at most in the numbers of a few lines (the stage table's and the summary's times)."""
    la, lb = a.splitlines(), b.splitlines()
    assert len(la) == len(lb)
    differing = [(x, y) for x, y in zip(la, lb, strict=True) if x != y]
    assert len(differing) <= 3, [x[:200] for x, _ in differing]
    for x, y in differing:
        assert _NUMBER.sub("#", x) == _NUMBER.sub("#", y)


def _two_runs_write_the_same_bytes(tmp_path, args):
    a, b = tmp_path / "a", tmp_path / "b"
    code = main([*args, "--out", str(a)])
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    other = subprocess.run([sys.executable, "-m", "ctubes", *args, "--out", str(b)], env=env, capture_output=True,
                           text=True, timeout=600)
    assert other.returncode == code, other.stderr
    names = _files(a)
    assert names == _files(b)
    assert {"tube.obj", "strips.dxf", "strips.svg", "strips.pdf", "design.lock.toml", ".ctubes-files"} <= set(names)
    for name in names:
        if name in ("result.json", "report.html"):
            continue
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    ra, rb = (json.loads((d / "result.json").read_text()) for d in (a, b))
    assert _without_times(ra) == _without_times(rb)
    _same_report((a / "report.html").read_text(), (b / "report.html").read_text())
    assert json.loads((a / ".ctubes-files").read_text()) == [n for n in names if n not in (".ctubes-files",
                                                                                         ".ctubes.lock")]


def test_two_runs_of_a_design_write_the_same_bytes(tmp_path):
    # Raster nesting in both processes (the in-process run's sparrow is replaced by conftest, the subprocess's is
    # not): the two must nest alike. Sparrow's own repeatability for a seed is tested in test_fabrication_pack.
    _two_runs_write_the_same_bytes(tmp_path, [*ARGS, "--set", "fabrication.nesting=raster"])


@pytest.mark.slow
@pytest.mark.sparrow  # the default run as a user gets it, sparrow nesting in both processes (cold: ~7 s each)
def test_two_runs_of_the_default_design_with_sparrow_write_the_same_bytes(tmp_path):
    _two_runs_write_the_same_bytes(tmp_path, ARGS)


@pytest.mark.sparrow
def test_a_second_run_into_the_same_folder_rewrites_the_same_bytes(tmp_path):
    out = tmp_path / "run"
    args = ["run", "fig9-1-chamfer-closure", "--max-iterations", "2", "--quiet", "--set", "fabrication.enabled=false",
            "--out", str(out)]
    first_code = main(args)
    first = {n: (out / n).read_bytes() for n in _files(out) if n not in ("result.json", "report.html")}
    assert main(args) == first_code
    assert {n: (out / n).read_bytes() for n in _files(out) if n not in ("result.json", "report.html")} == first


def test_tube_obj_holds_the_vertices_at_full_precision(tmp_path):
    out = tmp_path / "run"
    main(["run", "fig9-1-chamfer-closure", "--max-iterations", "2", "--quiet", "--set", "fabrication.enabled=false",
          "--out", str(out)])
    tube = tube_params(load_design(out / "design.lock.toml")).tube()
    points, groups = read_obj_groups(out / "tube.obj")
    n = tube.M * tube.N
    # every float reads back exactly, so the planarity of the quads (1e-10) holds in the file too
    assert np.array_equal(points[:n].reshape(tube.M, tube.N, 3), tube.vertices)
    assert tube.metrics()["max_quad_nonplanarity"] < 1e-10


def test_flat_strips_and_supports_obj_keep_full_precision(tmp_path):
    """strips_flat.obj and supports.obj are written like tube.obj: every coordinate reads back exactly, so each
    flat quad keeps its 3D edges and diagonals to round-off (12 digits left errors of 1e-10 model units)."""
    from ctubes.fabrication import FabricationOptions, fabricate

    tube = tube_params(load_design("trefoil-lamp")).tube()
    fabricate(tube, FabricationOptions(tube_radius=12.0, formats=("obj", "supports"), nesting="raster"), tmp_path)
    points, groups = read_obj_groups(tmp_path / "strips_flat.obj")
    assert all(repr(float(v)) == v for line in (tmp_path / "strips_flat.obj").read_text().splitlines()
               if line.startswith("v ") for v in line.split()[1:3])
    V = tube.vertices
    worst = 0.0
    for s in range(tube.num_strips):
        faces = groups[f"strip_{s}"]
        A, B = V[:, s], V[:, (s + 1) % tube.N]
        for j, f in enumerate(faces):
            P3 = np.array([A[j], B[j], B[j + 1], A[j + 1]])
            P2 = points[np.asarray(f)]
            for a, b in ((0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)):
                worst = max(worst, abs(np.linalg.norm(P3[a] - P3[b]) - np.linalg.norm(P2[a] - P2[b])))
    assert worst < 1e-13
    assert all(repr(float(v)) == v for line in (tmp_path / "supports.obj").read_text().splitlines()
               if line.startswith("v ") for v in line.split()[1:4])
