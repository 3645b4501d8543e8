"""The shared L-BFGS-B driver behind optimize() and optimize_network(): a problem object and solve options."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ctubes.optimize.driver import DriverResult, SolveOptions, abnormal_status, minimize_lbfgsb


class Fn:
    """A DriverProblem from a plain ``vg(x) -> (f, g, values)`` function."""

    term_names = ("f",)
    weights = np.ones(1)

    def __init__(self, vg, x0, describe=lambda values: {}):
        self.vg, self.x0, self.describe = vg, np.asarray(x0, dtype=float), describe

    def value_and_grad(self, x):
        return self.vg(x)

    def name_values(self, values):
        return self.describe(values)


def lbfgsb(vg, x0, describe=lambda values: {}, **options):
    return minimize_lbfgsb(Fn(vg, x0, describe), SolveOptions(**options))


def quadratic(center):
    center = np.asarray(center, dtype=float)

    def vg(x):
        d = x - center
        return float(d @ d), 2 * d, np.array([float(d @ d)])

    return vg


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=1, max_size=6))
def test_quadratic_converges_to_its_center_and_best_is_lowest(center):
    c = np.array(center)
    r = lbfgsb(quadratic(c), np.zeros_like(c) + 1.0, max_iterations=100, gtol=1e-10, ftol=1e-14,
                        describe=lambda v: {"d2": float(v[0])})
    assert r.status == "converged"
    assert np.allclose(r.x_best, c, atol=1e-6)
    assert r.f_best <= min([r.f0] + [h["objective"] for h in r.history]) + 1e-15
    assert [h["iteration"] for h in r.history] == list(range(1, r.iterations + 1))
    assert all(set(h) == {"iteration", "objective", "grad_norm", "terms", "time_s"} for h in r.history)


def test_iteration_numbers_continue_after_first_iteration_and_history_is_extended():
    earlier = [{"iteration": 1, "objective": 9.0, "grad_norm": 1.0, "terms": {}, "time_s": 0.0}]
    r = lbfgsb(quadratic([3.0, -1.0]), np.zeros(2), max_iterations=50, gtol=1e-10, ftol=1e-14,
                        first_iteration=1, history=earlier)
    assert r.history is earlier
    assert [h["iteration"] for h in earlier] == list(range(1, r.iterations + 1))
    assert r.iterations > 1


def test_should_stop_interrupts_and_keeps_the_best_state():
    seen = []

    def stop(k, x, info):
        seen.append((k, sorted(info)))
        return k == 2

    r = lbfgsb(lambda x: (float(np.sum(x ** 4) + x @ x), 4 * x ** 3 + 2 * x, None),
                        np.full(3, 2.0), max_iterations=100, gtol=1e-12, ftol=1e-15, should_stop=stop)
    assert r.status == "interrupted" and r.message == "stopped by the callback"
    assert r.iterations == 2 and [k for k, _ in seen] == [1, 2]
    assert seen[0][1] == ["grad_norm", "objective", "terms"]
    assert r.f_best < r.f0


def test_nonfinite_evaluations_are_backed_off_and_counted():
    def vg(x):
        if x[0] < -0.5:  # outside the domain the objective is NaN
            return float("nan"), np.full_like(x, np.nan), None
        d = x - np.array([-0.4])
        return float(d @ d) + 100.0 * max(0.0, float(-x[0])) ** 3, 2 * d, None

    for mode in ("last", "best"):
        r = lbfgsb(vg, np.array([10.0]), max_iterations=200, gtol=1e-8, ftol=1e-14,
                            backoff_gradient=mode)
        assert np.isfinite(r.f_best) and r.x_best[0] >= -0.5
        if r.nonfinite:
            assert r.message.endswith(f"; {r.nonfinite} non-finite evaluation(s) backed off")


def test_start_checks_messages():
    bad = lbfgsb(lambda x: (float("inf"), x, None), np.zeros(2), max_iterations=5, gtol=1e-5, ftol=1e-10)
    assert (bad.status, bad.message) == ("failed", "the objective is not finite at the initial parameters")
    assert bad.evaluations == 1 and bad.history == []
    none = lbfgsb(quadratic([1.0]), np.zeros(1), max_iterations=0, gtol=1e-5, ftol=1e-10)
    assert (none.status, none.message, none.iterations) == ("max_iterations", "no iterations left", 0)
    assert none.solve_s == 0.0 and np.all(none.last_g == 0)


def test_max_iterations_status_and_progress_every_iteration():
    calls = []
    r = lbfgsb(lambda x: (float(np.sum((x[1:] - x[:-1] ** 2) ** 2) + np.sum((1 - x) ** 2)),
                                   _rosen_grad(x), None),
                        np.full(4, -1.0), max_iterations=3, gtol=1e-12, ftol=1e-15,
                        progress=lambda k, f, g, v, t: calls.append(k))
    assert r.status == "max_iterations" and r.iterations == 3
    assert calls == [1, 2, 3]
    assert isinstance(r, DriverResult) and r.evaluations >= 4 and r.eval_ms >= 0


def _rosen_grad(x):
    r = x[1:] - x[:-1] ** 2
    g = -2 * (1 - x)
    g[1:] += 2 * r
    g[:-1] += -4 * x[:-1] * r
    return g


def test_abnormal_status_is_still_public_from_the_solver():
    from ctubes.optimize.solver import abnormal_status as from_solver
    assert from_solver is abnormal_status
    assert abnormal_status(1.0, np.array([1.0]), 1e-5)[0] == "stalled"


@pytest.mark.parametrize("mode", ["last", "best"])
def test_backoff_gradient_choice(mode):
    calls = {"n": 0}
    g_good = np.array([1.0, 0.0])

    def vg(x):
        calls["n"] += 1
        if calls["n"] == 3:  # one NaN evaluation inside the line search
            return float("nan"), np.full(2, np.nan), None
        return float(x @ x), 2 * x, None

    r = lbfgsb(vg, g_good, max_iterations=20, gtol=1e-10, ftol=1e-14, backoff_gradient=mode)
    assert r.nonfinite == 1
    assert r.f_best < 1e-8


def test_start_name_of_the_problem_and_an_explicit_start():
    problem = Fn(lambda x: (float("nan") if x[0] > 5 else float(x @ x), 2 * x, None), [9.0])
    problem.start_name = "state"
    bad = minimize_lbfgsb(problem, SolveOptions(max_iterations=5))
    assert bad.message == "the objective is not finite at the initial state"
    good = minimize_lbfgsb(problem, SolveOptions(max_iterations=50, gtol=1e-10), x0=np.array([1.0]))
    assert good.status == "converged" and abs(good.x_best[0]) < 1e-6 and good.f0 == 1.0
