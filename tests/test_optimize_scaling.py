"""Block scaling of the variables (a diagonal preconditioner) and the L-BFGS memory in the shared driver."""

import numpy as np
import pytest
from scipy.optimize import minimize

from _solver_spy import spy_on_driver_options
from ctubes.optimize import solver
from ctubes.optimize.driver import DEFAULT_MAXCOR, SolveOptions, block_scales, minimize_lbfgsb


class Bowl:
    """``f = sum_i c_i (x_i - m_i)^2``: curvature ``c`` differs between the two blocks."""

    term_names = ("f",)
    weights = np.ones(1)

    def __init__(self, c, m, x0):
        self.c, self.m, self.x0 = (np.asarray(v, dtype=float) for v in (c, m, x0))
        self.seen = []

    def value_and_grad(self, x):
        self.seen.append(np.array(x))
        d = x - self.m
        f = float(self.c @ d**2)
        return f, 2 * self.c * d, np.array([f])

    def name_values(self, values):
        return {"f": float(values[0])}


def test_block_scales_equalize_the_blocks_gradient_rms_with_geometric_mean_one():
    g = np.array([1e-3, -2e-3, 5.0, 4.0, 3.0, 0.7])
    blocks = [slice(0, 2), slice(2, 5), slice(5, 6)]
    s = block_scales(g, blocks)
    rms = [np.sqrt(np.mean((s * g)[b] ** 2)) for b in blocks]
    assert np.allclose(rms, rms[0])
    assert np.isclose(np.exp(np.mean([np.log(s[b][0]) for b in blocks])), 1.0)
    assert all(np.all(s[b] == s[b][0]) for b in blocks)


def test_one_block_zero_gradients_and_extremes_keep_or_clip_the_scale():
    g = np.array([3.0, 4.0, 0.0, 0.0])
    assert np.array_equal(block_scales(g, [slice(0, 4)]), np.ones(4))  # one block: exactly ones
    assert np.array_equal(block_scales(g, [slice(0, 2), slice(2, 4)]), np.ones(4))  # the zero block has no scale
    assert np.array_equal(block_scales(g, None), np.ones(4))
    s = block_scales(np.array([1e-12, 1e12]), [slice(0, 1), slice(1, 2)], limit=100.0)
    assert s.tolist() == [100.0, 0.01]


def _solve(problem, **options):
    return minimize_lbfgsb(problem, SolveOptions(max_iterations=200, gtol=1e-9, ftol=1e-15, **options))


def test_one_block_is_bit_for_bit_the_unscaled_run():
    args = ([1.0, 3.0, 1e3], [0.5, -1.0, 2.0], [0.0, 0.0, 0.0])
    plain, one = _solve(Bowl(*args)), _solve(Bowl(*args), blocks=[slice(0, 3)])
    assert plain.iterations == one.iterations
    assert np.array_equal(plain.x_best, one.x_best)


def test_scaled_blocks_reach_the_same_minimum_and_report_unscaled_values():
    # block 1 is 1e4 times stiffer than block 0: with the scales the start's gradients are equal
    c, m = [1.0, 1.0, 1e4, 1e4], [2.0, -1.0, 0.3, 0.1]
    problem = Bowl(c, m, np.zeros(4))
    seen_by_hooks = []
    r = _solve(problem, blocks=[slice(0, 2), slice(2, 4)],
               on_iteration=lambda k, x, f, values, evaluations: seen_by_hooks.append(np.array(x)))
    assert r.status == "converged"
    assert np.allclose(r.x_best, m, atol=1e-6)
    # the problem and the hooks see x itself, never the scaled variables
    assert any(np.allclose(x, m, atol=1e-6) for x in problem.seen)
    assert np.allclose(seen_by_hooks[-1], m, atol=1e-5)
    assert r.history[-1]["objective"] == pytest.approx(r.f_best, abs=1e-12)


def test_scaled_blocks_stop_on_the_gradient_over_x_not_the_scaled_one():
    # quartic bowls, the second block 1e4 times stiffer: the scales are 1e2 and 1e-2, and scipy's own test on
    # max|s * g| <= 1e-6 alone stops with max|g| = 5.9e-5 (measured)
    c, m = np.array([1.0, 1.0, 1e4, 1e4]), np.array([1.0, 0.5, 1.0, -0.5])

    class Quartic(Bowl):
        def value_and_grad(self, x):
            d = x - self.m
            f = float(self.c @ d**4)
            return f, 4 * self.c * d**3, np.array([f])

    problem = Quartic(c, m, np.zeros(4))
    r = minimize_lbfgsb(problem, SolveOptions(max_iterations=500, gtol=1e-6, ftol=0.0,
                                              blocks=[slice(0, 2), slice(2, 4)]))
    assert r.status == "converged" and "PGTOL" in r.message
    assert np.abs(r.g_best).max() <= 1e-6


def test_maxcor_reaches_scipy():
    captured = {}

    def spy(*args, **kwargs):
        captured.update(kwargs["options"])
        return minimize(*args, **kwargs)

    problem = Bowl([1.0, 2.0], [1.0, 1.0], [0.0, 0.0])
    minimize_lbfgsb(problem, SolveOptions(max_iterations=20), minimizer=spy)
    assert captured["maxcor"] == DEFAULT_MAXCOR
    minimize_lbfgsb(problem, SolveOptions(max_iterations=20, maxcor=23), minimizer=spy)
    assert captured["maxcor"] == 23


def test_tube_stages_hand_their_variable_blocks_to_the_driver(monkeypatch):
    from ctubes import regular_polygon
    from ctubes.optimize import Problem, Stage, Term, TubeParams

    captured = spy_on_driver_options(monkeypatch, "blocks", "maxcor")
    params = TubeParams.from_curve("trefoil", 9, 25, regular_polygon(3, 0.3))
    stage = Stage("s", ["plane_normals", "apex"], terms=[Term("closure"), Term("unit_normals")], max_iterations=2)
    solver.optimize(params, stage, progress=False)
    expected = [(b.name, b.offset, b.size) for b in Problem(params, stage).blocks]
    assert [n for n, _, _ in expected] == ["plane_normals", "apex"]
    assert captured["blocks"] == [slice(o, o + n) for _, o, n in expected]
    assert captured["maxcor"] == solver.LBFGS.maxcor
    monkeypatch.setattr(solver, "LBFGS", solver.LbfgsSettings(maxcor=7, block_scaling=False))
    solver.optimize(params, stage, progress=False)
    assert captured["blocks"] is None and captured["maxcor"] == 7
