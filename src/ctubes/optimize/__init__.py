"""Optimization of C-tubes: Algorithm 2 with the objective terms of sections 4.3 to 4.5.

>>> from ctubes.optimize import TubeParams, Stage, Term, optimize
>>> from ctubes import regular_polygon
>>> p = TubeParams.from_curve("trefoil", 18, 199, regular_polygon(3, 0.3))
>>> r = optimize(p, Stage("demo", ["control_points"], terms=[Term("target_fit"), Term("closure", 100.0)],
...                       max_iterations=2), progress=False)
>>> r.iterations <= 2 and r.status in ("max_iterations", "converged")
True
"""

from .objective import Problem
from .params import TubeParams
from .solver import OptimizeResult, optimize, run_stages
from .stage import VARIABLES, Stage
from .symmetry import Symmetry
from .terms import TERMS, ArgInfo, Term, TermInfo, cross_section_diameters

__all__ = [
    "TERMS",
    "VARIABLES",
    "ArgInfo",
    "OptimizeResult",
    "Problem",
    "Stage",
    "Symmetry",
    "Term",
    "TermInfo",
    "TubeParams",
    "cross_section_diameters",
    "optimize",
    "run_stages",
]
