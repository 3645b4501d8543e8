"""Optimization of C-tubes: Algorithm 2 with the objective terms of sections 4.3 to 4.5.

Fig. 9 (1): fit the trefoil with 3-fold symmetry while closing it up to a cyclic shift
(``optimize`` then returns an :class:`OptimizeResult`; see ``benchmarks/table1.py``):

>>> from ctubes.optimize import TERMS, Stage, Symmetry, Term, TubeParams
>>> from ctubes import regular_polygon
>>> p = TubeParams.from_curve("trefoil", 18, 199, regular_polygon(3, 0.3))
>>> stage = Stage("fig9-1", ["control_points"], terms=[Term("target_fit"), Term("closure", 100.0)],
...               symmetry=Symmetry("rotation", order=3))
>>> TERMS["closure"].equation, [t.name for t in stage.all_terms()]
('eq. (6)', ['target_fit', 'closure', 'gluing_edges'])
"""

from ctubes.optimize.objective import Problem
from ctubes.optimize.params import TubeParams
from ctubes.optimize.solver import OptimizeResult, optimize, run_stages
from ctubes.optimize.stage import VARIABLES, Stage
from ctubes.optimize.symmetry import Symmetry
from ctubes.optimize.terms import TERMS, ArgInfo, Term, TermInfo, cross_section_diameters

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
