"""The smoothing preconditioner of the plane normals (ctubes.optimize.precondition) and the driver's transforms."""

import numpy as np
import pytest

from _solver_spy import spy_on_driver_options
from ctubes import regular_polygon
from ctubes.optimize import Problem, Stage, Symmetry, Term, TubeParams, solver
from ctubes.optimize.driver import SolveOptions, minimize_lbfgsb
from ctubes.optimize.precondition import second_difference_gram, smoothing_factor, smoothing_transform


def _trefoil_problem(terms, symmetry=None, M=25):
    params = TubeParams.from_curve("trefoil", 9, M, regular_polygon(3, 0.3))
    return Problem(params, Stage("s", ["plane_normals"], terms=terms, symmetry=symmetry, max_iterations=5))


@pytest.mark.parametrize("symmetry", [None, Symmetry("rotation", 3)])
def test_the_gram_matrix_is_the_smoothness_quadratic_of_the_free_raw_normals(symmetry):
    # x^T H x must be eq. (10)'s sum of squared second differences of the expanded raw normals, with the
    # symmetry's rotations and the closed seam
    problem = _trefoil_problem([Term("normal_smoothness")], symmetry)
    block = problem.blocks[0]
    H = second_difference_gram(block.expansion, block.base0.shape, block.free, problem.closed)
    rng = np.random.default_rng(0)
    x = rng.standard_normal(block.size)
    base = np.zeros(block.base0.size)
    base[block.free] = x
    P = block.expansion.apply_numpy(base.reshape(block.base0.shape))[:-1]
    D = np.roll(P, -1, axis=0) + np.roll(P, 1, axis=0) - 2.0 * P
    assert x @ H @ x == pytest.approx(np.sum(D**2), rel=1e-12)


def test_the_factor_inverts_the_shifted_gram_matrix_with_largest_singular_value_one():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((8, 12))  # singular, as eq. (10) is (it does not see constant normals)
    H = A.T @ A
    B = smoothing_factor(H, shift=1e-2)
    mu = 1e-2 * H.diagonal().max()
    assert np.allclose(B @ B.T, mu * np.linalg.inv(H + mu * np.eye(12)))
    assert np.linalg.svd(B, compute_uv=False).max() == pytest.approx(1.0, rel=1e-9)
    assert np.array_equal(smoothing_factor(np.zeros((3, 3))), np.eye(3))


def test_a_transform_only_where_the_stage_smooths_free_normals():
    problem = _trefoil_problem([Term("closure"), Term("normal_smoothness", 0.1)], Symmetry("rotation", 3))
    sl, B, k = smoothing_transform(problem)
    assert (sl.start, sl.stop, k) == (0, problem.x0.size, 1) and B.shape == (problem.x0.size,) * 2
    assert smoothing_transform(_trefoil_problem([Term("closure")])) is None
    assert smoothing_transform(_trefoil_problem([Term("closure"), Term("normal_smoothness", 0.0)])) is None
    assert smoothing_transform(problem, max_size=problem.x0.size - 1) is None
    # a stage leaning on the gluing-edge barrier of eq. (8) (Fig. 10's fold-over repair) keeps plain variables
    barrier = [Term("closure"), Term("normal_smoothness", 0.1), Term("gluing_edges", 100.0)]
    assert smoothing_transform(_trefoil_problem(barrier, Symmetry("rotation", 3))) is None


def test_without_symmetry_the_factor_acts_on_rows_and_equals_the_dense_one():
    # no symmetry: every component of a row is expanded alike, so B = B_rows (x) I_3 exactly
    problem = _trefoil_problem([Term("closure"), Term("normal_smoothness", 0.1)])
    sl, B_rows, k = smoothing_transform(problem)
    block = problem.blocks[0]
    assert k == 3 and B_rows.shape == (block.size // 3,) * 2
    H = second_difference_gram(block.expansion, block.base0.shape, block.free, problem.closed)
    assert np.allclose(np.kron(B_rows, np.eye(3)), smoothing_factor(H), atol=1e-12)


class Chain:
    """``f = |L x|^2 + eps |x - m|^2`` with ``L`` cyclic second differences: the smoothness's conditioning."""

    term_names, weights = ("f",), np.ones(1)

    def __init__(self, n=60, eps=1e-6):
        eye = np.eye(n)
        self.L = np.roll(eye, 1, axis=1) + np.roll(eye, -1, axis=1) - 2 * eye
        self.eps, self.m = eps, np.sin(np.linspace(0, 2 * np.pi, n, endpoint=False)) + 0.3
        self.x0 = np.zeros(n)

    def value_and_grad(self, x):
        r, d = self.L @ x, x - self.m
        f = float(r @ r + self.eps * d @ d)
        return f, 2 * (self.L.T @ r + self.eps * d), np.array([f])

    def name_values(self, values):
        return {"f": float(values[0])}


def test_the_transform_reaches_the_same_minimum_in_fewer_iterations_and_reports_x():
    chain = Chain()
    H = chain.L.T @ chain.L
    options = dict(max_iterations=5000, gtol=1e-10, ftol=0.0)
    plain = minimize_lbfgsb(chain, SolveOptions(**options))
    pre = minimize_lbfgsb(chain, SolveOptions(**options, transforms=[(slice(0, 60), smoothing_factor(H, 1e-4), 1)]))
    assert pre.status == "converged" and np.abs(pre.g_best).max() <= 1e-10
    exact = np.linalg.solve(H + chain.eps * np.eye(60), chain.eps * chain.m)
    assert np.allclose(pre.x_best, exact, atol=1e-4) and np.allclose(plain.x_best, exact, atol=1e-4)
    assert pre.iterations < plain.iterations / 2
    assert pre.history[-1]["objective"] == pytest.approx(pre.f_best, abs=1e-15)


def test_tube_stages_hand_the_smoothing_transform_to_the_driver(monkeypatch):
    captured = spy_on_driver_options(monkeypatch, "transforms", "maxcor")
    params = TubeParams.from_curve("trefoil", 9, 25, regular_polygon(3, 0.3))
    stage = Stage("s", ["plane_normals"], terms=[Term("closure"), Term("normal_smoothness", 0.1)], max_iterations=2)
    solver.optimize(params, stage, progress=False)
    [(sl, B, k)] = captured["transforms"]
    assert B.shape == ((sl.stop - sl.start) // k,) * 2
    assert captured["maxcor"] == solver.LBFGS.smoothed_maxcor != solver.LBFGS.maxcor
    monkeypatch.setattr(solver, "LBFGS", solver.LbfgsSettings(smoothing=False))
    solver.optimize(params, stage, progress=False)
    assert captured["transforms"] is None and captured["maxcor"] == solver.LBFGS.maxcor
