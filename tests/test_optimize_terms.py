"""Gradients of every objective term against central finite differences, and the TERMS registry."""

from __future__ import annotations

import gpytoolbox
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ctubes import regular_polygon
from ctubes.optimize import TERMS, ArgInfo, Problem, Stage, Term, TubeParams

CONTRACT_TERMS = {"target_fit", "pointwise_fit", "closure", "closure_exact", "gluing_edges", "normal_smoothness",
                  "apex_smoothness", "unit_normals", "diameter", "surface", "orientation", "tangency",
                  "quad_distance", "self_repulsion", "end_match"}


def test_registry_is_complete():
    assert set(TERMS) == CONTRACT_TERMS
    for name, info in TERMS.items():
        assert info.name == name
        assert info.equation and info.summary
        assert info.prepare is not None and info.evaluate is not None
        for arg in info.args.values():
            assert isinstance(arg, ArgInfo) and arg.type and arg.doc
            assert not (arg.required and arg.default is not None)


def test_term_validation():
    with pytest.raises(ValueError, match="unknown term"):
        Term("closur")
    with pytest.raises(ValueError, match="unknown argument"):
        Term("closure_exact", 1.0, {"shfit": 1})
    with pytest.raises(ValueError, match="missing required"):
        Term("orientation", 1.0, {"quads": [1]})
    with pytest.raises(ValueError, match="weight"):
        Term("closure", -1.0)


def _small_params(nonplanar: bool) -> TubeParams:
    rng = np.random.default_rng(0)
    p = TubeParams.from_curve("trefoil", 6, 31, regular_polygon(3, 0.3))
    X = p.directrix()
    from ctubes import bisector_normals

    P = bisector_normals(X) + 0.05 * rng.normal(size=(31, 3))
    if nonplanar:
        P = P[:, None, :] + 0.03 * rng.normal(size=(31, 3, 3))
    a = 1.0 + 0.05 * rng.normal(size=31)
    return p.replace(plane_normals=P, apex=a, theta=0.2, scale=1.1)


def _all_terms(p: TubeParams) -> list[Term]:
    X = p.directrix()
    plane = np.array([[-5.0, -5.0, 0.4], [5.0, -5.0, 0.5], [0.0, 5.0, 0.6]])  # one big tilted triangle
    sphere_v, sphere_f = gpytoolbox.icosphere(2)
    return [
        Term("target_fit", 1.0, {"target": (X * 1.05 + 0.01).tolist()}),
        Term("pointwise_fit", 1.0, {"target": (X + 0.02).tolist()}),
        Term("closure"),
        Term("closure_exact", 1.0, {"shift": 1}),
        Term("gluing_edges", 1.0, {"l_min": 2.0}),  # active everywhere
        Term("normal_smoothness"),
        Term("apex_smoothness"),
        Term("unit_normals"),
        Term("diameter", 1.0, {"target": 0.4}),
        Term("surface", 1.0, {"vertices": plane.tolist(), "faces": [[0, 1, 2]], "curves": [0, 1]}),
        Term("surface", 1.0, {"vertices": (3.0 * sphere_v).tolist(), "faces": sphere_f.tolist(), "curves": [2]}),
        Term("orientation", 1.0, {"strip": 1, "quads": [3, 10], "directions": [0.0, 0.3, 1.0]}),
        Term("tangency", 1.0, {"quad_a": [0, 2], "quad_b": [2, 17]}),
        Term("quad_distance", 1.0, {"quad_a": [0, 2], "quad_b": [1, 17], "distance": 10.0}),
        Term("self_repulsion", 1.0, {"distance": 3.0}),
        Term("end_match", 1.0, {"index": 12, "shift": 2}),
    ]


def test_every_term_gradient_matches_central_differences():
    """Per term: the reverse-mode Jacobian of the term values along random directions."""
    p = _small_params(nonplanar=False)
    stage = Stage("grad", ["control_points", "plane_normals", "apex", "theta", "scale"], terms=_all_terms(p))
    prob = Problem(p, stage)
    f = jax.jit(prob.term_values)
    jac = jax.jit(jax.jacrev(prob.term_values))
    x = jnp.asarray(prob.x0)
    dyn = prob.host_data(prob.x0)
    J = np.asarray(jac(x, dyn))
    values = np.asarray(f(x, dyn))
    assert np.all(values > 0), dict(zip(prob.term_names, values, strict=True))  # every term is active here
    rng = np.random.default_rng(1)
    h = 1e-5
    for _ in range(3):
        v = rng.normal(size=prob.x0.size)
        v /= np.linalg.norm(v)
        xp, xm = prob.x0 + h * v, prob.x0 - h * v
        # the surface term's closest triangles are picked per iterate, outside jit
        fd = (np.asarray(f(jnp.asarray(xp), prob.host_data(xp))) - np.asarray(f(jnp.asarray(xm), prob.host_data(xm))))
        fd /= 2 * h
        ad = J @ v
        scale = np.maximum(np.abs(ad), np.linalg.norm(J, axis=1) * 1e-3)
        err = np.abs(fd - ad) / scale
        bad = {n: float(e) for n, e in zip(prob.term_names, err, strict=True) if e > 1e-6}
        assert not bad, bad


def test_solver_gradient_with_nonplanar_cross_sections():
    """The optimizer's own compiled value-and-gradient, (M, N, 3) normals, every term weighted to O(1)."""
    p = _small_params(nonplanar=True)
    terms = _all_terms(p)
    probe = Problem(p, Stage("probe", ["theta"], terms=terms))
    values0 = np.asarray(probe.value_and_grad(probe.x0)[2])
    assert np.all(values0 > 0)
    rng = np.random.default_rng(2)
    for t, v in zip(terms, values0, strict=True):
        t.weight = float(rng.uniform(0.5, 2.0) / v)
    prob = Problem(p, Stage("grad", ["control_points", "plane_normals", "apex", "theta", "scale"], terms=terms))
    J, g, values = prob.value_and_grad(prob.x0)
    assert J == pytest.approx(float(np.dot(prob.weights, values)), rel=1e-12)
    h = 1e-5
    for _ in range(3):
        v = rng.normal(size=g.size)
        v /= np.linalg.norm(v)
        fd = (prob.value_and_grad(prob.x0 + h * v)[0] - prob.value_and_grad(prob.x0 - h * v)[0]) / (2 * h)
        assert abs(fd - g @ v) <= 1e-6 * max(abs(g @ v), 1e-3 * np.linalg.norm(g))


def test_closure_terms_vanish_on_a_closed_prism():
    # a circle with bisecting planes sweeps a closed prism: closure terms are 0 at shift 0, not at shift 1
    p = TubeParams.from_curve("circle", 12, 61, regular_polygon(4, 0.1))
    terms = [Term("closure"), Term("closure_exact"), Term("end_match"), Term("closure_exact", 1.0, {"shift": 1})]
    values = Problem(p, Stage("c", ["theta"], terms=terms)).values(np.zeros(1) + p.theta)
    assert values["closure"] < 1e-20 and values["closure_exact"] < 1e-20 and values["end_match"] < 1e-20
    assert values["closure_exact#2"] > 0.1


def test_target_fit_closest_points_from_kd_trees_match_the_distance_matrix(monkeypatch):
    """Above DENSE_CHAMFER_MAX the minima of eq. (5) come from k-d trees on the host: same value and gradient."""
    from ctubes.optimize import chamfer_distance

    p = TubeParams.from_curve("trefoil", 12, 301, regular_polygon(3, 0.3))
    rng = np.random.default_rng(3)
    target = p.directrix()[::2] * 1.05 + 0.01 * rng.normal(size=(151, 3))
    stage = Stage("fit", ["control_points"], terms=[Term("target_fit", 1.0, {"target": target.tolist()})])
    x = None
    results = {}
    for name, limit in (("dense", 10**9), ("tree", 0)):
        monkeypatch.setattr(chamfer_distance, "DENSE_CHAMFER_MAX", limit)
        prob = Problem(p, stage)
        assert bool(prob._host) == (name == "tree")
        x = prob.x0 + 0.02 * rng.normal(size=prob.x0.size) if x is None else x
        results[name] = prob.value_and_grad(x)
    (J0, g0, _), (J1, g1, _) = results["dense"], results["tree"]
    assert J1 == pytest.approx(J0, rel=1e-10) and J0 > 1e-4
    np.testing.assert_allclose(g1, g0, rtol=1e-8, atol=1e-10 * np.abs(g0).max())
