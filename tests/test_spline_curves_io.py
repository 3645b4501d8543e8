"""Splines, built-in curves, polyline files and mesh export."""

import numpy as np
import pytest

import ctubes
from ctubes.core.curves import load_polyline, sample_curve
from ctubes.core.spline import sampling_matrix
from ctubes.errors import InvalidInputError
from ctubes.io import write_obj, write_ply
from ctubes.io.mesh import read_obj_groups


@pytest.mark.parametrize("closed", [True, False])
def test_spline_interpolates_control_points(closed):
    rng = np.random.default_rng(0)
    K, per = 9, 7
    Q = rng.normal(size=(K, 3))
    M = K * per + 1 if closed else (K - 1) * per + 1
    X = ctubes.sample_spline(Q, M, closed)
    np.testing.assert_allclose(X[::per][:K], Q, atol=1e-12)
    if closed:
        np.testing.assert_array_equal(X[0], X[-1])


def test_periodic_spline_is_c2_across_the_seam():
    Q = sample_curve("trefoil", 12)
    X = ctubes.sample_spline(Q, 1201, closed=True)
    d2 = X[2:] - 2 * X[1:-1] + X[:-2]
    seam = X[1] - 2 * X[0] + X[-2]
    assert np.linalg.norm(seam - d2[0]) < 5 * np.abs(np.diff(d2, axis=0)).max()


def test_sampling_matrix_is_cached_and_read_only():
    S = sampling_matrix(6, 40, True)
    assert S is sampling_matrix(6, 40, True)
    with pytest.raises(ValueError):
        S[0, 0] = 1.0


def test_builtin_curves_are_closed_or_open_as_declared():
    for name, spec in ctubes.CURVES.items():
        f = spec.function
        ends = np.asarray(f(np.array([0.0, 1.0])))
        assert (np.linalg.norm(ends[0] - ends[1]) < 1e-12) == spec.closed, name


def test_trefoil_matches_section_4_3_1():
    t = 0.3
    s = 2 * np.pi * t
    expected = [np.cos(s) + 2 * np.cos(2 * s), np.sin(s) - 2 * np.sin(2 * s), -np.sin(3 * s)]
    f = ctubes.CURVES["trefoil"].function
    np.testing.assert_allclose(np.asarray(f(np.array([t])))[0], expected, atol=1e-14)


@pytest.mark.parametrize("name", ["trefoil", "figure_eight", "torus_knot", "helix", "circle", "ellipse"])
def test_parametric_curves_sample_with_numpy_and_trace_with_jax(name):
    """Sampling a design's curve runs no JAX (no compile at load); a JAX argument or tracer still traces."""
    import jax
    import jax.numpy as jnp

    from ctubes.core.curves import CURVES

    f = CURVES[name].function
    t = np.linspace(0.0, 1.0, 7)
    sampled = f(t)
    assert type(sampled) is np.ndarray and sampled.shape == (7, 3)
    np.testing.assert_allclose(np.asarray(f(jnp.asarray(t))), sampled, rtol=0, atol=1e-14)
    assert isinstance(f(jnp.asarray(t)), jax.Array)
    h = 1e-6  # forward mode through the curve (the smooth construction's X'), against a central difference
    central = (f(0.3 + h) - f(0.3 - h)) / (2 * h)
    np.testing.assert_allclose(np.asarray(jax.jacfwd(f)(0.3)), central, rtol=1e-6, atol=1e-6)


def test_unknown_curve_and_parameter():
    with pytest.raises(InvalidInputError, match="unknown curve 'trefoi'"):
        sample_curve("trefoi", 10)
    with pytest.raises(InvalidInputError, match=r"unknown parameter\(s\) \['radius'\]"):
        sample_curve("trefoil", 10, radius=2)


def test_polyline_round_trip(tmp_path):
    X = sample_curve("helix", 30)
    np.save(tmp_path / "c.npy", X)
    np.savetxt(tmp_path / "c.csv", X, delimiter=",", header="x,y,z", comments="")
    (tmp_path / "c.obj").write_text("".join(f"v {a} {b} {c}\n" for a, b, c in X[::-1])
                                    + "l " + " ".join(str(len(X) - k) for k in range(len(X))) + "\n")
    for name in ("c.npy", "c.csv", "c.obj"):
        np.testing.assert_allclose(load_polyline(tmp_path / name), X, atol=1e-12, err_msg=name)
    with pytest.raises(InvalidInputError, match="does not exist"):
        load_polyline(tmp_path / "missing.obj")
    (tmp_path / "bad.csv").write_text("1,2\n3,4\n")
    with pytest.raises(InvalidInputError, match=r"expected \(M, 3\)"):
        load_polyline(tmp_path / "bad.csv")


def _trefoil_tube():
    X = ctubes.sample_spline(sample_curve("trefoil", 18), 61, closed=True)
    return ctubes.build_tube(X, ctubes.regular_polygon(3, 0.3))


def _signed_volume(points, faces):
    vol = 0.0
    for f in faces:
        p = points[list(f)]
        for k in range(1, len(f) - 1):
            vol += np.dot(p[0], np.cross(p[k], p[k + 1])) / 6
    return vol


def test_obj_groups_strips_and_orients_outward(tmp_path):
    X = np.c_[np.zeros(6), np.zeros(6), np.linspace(0, 1, 6)]
    tube = ctubes.build_tube(X, ctubes.regular_polygon(5, 0.4))
    write_obj(tmp_path / "t.obj", tube, directrix=True, caps=True)
    points, groups = read_obj_groups(tmp_path / "t.obj")
    assert [g for g in groups if g.startswith("strip")] == [f"strip_{s}" for s in range(5)]
    assert all(len(groups[f"strip_{s}"]) == 5 for s in range(5))
    faces = [f for name, fs in groups.items() if name != "directrix" for f in fs]
    volume = _signed_volume(points, faces)
    area = 0.5 * 5 * 0.4**2 * np.sin(2 * np.pi / 5)
    assert volume == pytest.approx(area * 1.0, rel=1e-9)  # a closed, outward-oriented prism


def test_obj_and_ply_vertices_match_tube(tmp_path):
    tube = _trefoil_tube()
    write_obj(tmp_path / "t.obj", tube)
    write_ply(tmp_path / "t.ply", tube)
    points, groups = read_obj_groups(tmp_path / "t.obj")
    np.testing.assert_allclose(points, tube.vertices.reshape(-1, 3), rtol=1e-11)
    lines = (tmp_path / "t.ply").read_text().splitlines()
    assert lines[3] == f"element vertex {tube.M * tube.N}"
    header_end = lines.index("end_header")
    faces = lines[header_end + 1 + tube.M * tube.N:]
    assert len(faces) == 3 * (tube.M - 1)
    assert {line.split()[-1] for line in faces} == {"0", "1", "2"}


def test_write_is_atomic_on_failure(tmp_path):
    from ctubes.io.atomic import atomic_write

    target = tmp_path / "t.obj"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_write(target) as f:
        f.write("half of a new file")
        raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert list(tmp_path.iterdir()) == [target]
