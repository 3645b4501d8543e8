"""The declared symmetry must fit the declared curve: found with its step, or refused (issue #16)."""

import numpy as np
import pytest

from ctubes.core.curves import sample_curve
from ctubes.core.generatrix import regular_polygon
from ctubes.errors import InvalidInputError
from ctubes.optimize import Stage, Symmetry, Term, TubeParams
from ctubes.optimize.objective import Problem
from ctubes.optimize.symmetry import resolve


def knot(p, q, K):
    return sample_curve("torus_knot", K, p=p, q=q)


# (curve, K, correct order, its step, a wrong order)
CASES = [
    ("torus(2,5)", lambda K: knot(2, 5, K), 20, 5, 2, 4),
    ("torus(3,7)", lambda K: knot(3, 7, K), 28, 7, None, 4),
    ("trefoil", lambda K: sample_curve("trefoil", K), 18, 3, 1, 2),
]


@pytest.mark.parametrize("name, curve, K, order, step, wrong", CASES, ids=[c[0] for c in CASES])
def test_correct_order_is_found_with_its_step(name, curve, K, order, step, wrong):
    Q = curve(K)
    sym, mismatch = resolve(Symmetry("rotation", order), Q, closed=True)
    assert mismatch < 1e-9
    if step is not None:
        assert sym.step == step
    # the symmetrized start is the declared curve itself
    params = TubeParams(control_points=Q, M=K * 5 + 1, profile=regular_polygon(3, 0.1), closed=True)
    problem = Problem(params, Stage("s", ["control_points"], terms=[Term("closure")], symmetry=sym))
    start = np.asarray(problem.full_arrays(problem.x0)[0])
    np.testing.assert_allclose(start, Q, atol=1e-9 * np.ptp(Q))


@pytest.mark.parametrize("name, curve, K, order, step, wrong", CASES, ids=[c[0] for c in CASES])
def test_wrong_order_is_refused_with_how_far_off(name, curve, K, order, step, wrong):
    Q = curve(K)
    params = TubeParams(control_points=Q, M=K * 5 + 1, profile=regular_polygon(3, 0.1), closed=True)
    with pytest.raises(InvalidInputError, match=r"symmetry: no \d+-fold rotation .* off by [0-9.]+"):
        Problem(params, Stage("s", ["control_points"], terms=[Term("closure")],
                              symmetry=Symmetry("rotation", wrong)))


def test_a_given_wrong_step_is_refused():
    Q = knot(2, 5, 20)
    params = TubeParams(control_points=Q, M=101, profile=regular_polygon(3, 0.1), closed=True)
    with pytest.raises(InvalidInputError, match="72 degrees"):
        Problem(params, Stage("s", ["control_points"], terms=[Term("closure")],
                              symmetry=Symmetry("rotation", 5, step=1)))


def test_step_must_be_coprime():
    with pytest.raises(InvalidInputError, match="symmetry.step"):
        Symmetry("rotation", 6, step=2)
