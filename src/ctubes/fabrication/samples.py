"""Sample tubes for fabrication tests and benchmarks, made without the optimizer."""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from ctubes.core.curves import sample_curve
from ctubes.core.generatrix import regular_polygon
from ctubes.core.mtube import defect_angle
from ctubes.core.spline import sample_spline
from ctubes.core.tube import build_tube

__all__ = ["closing_trefoil"]


def closing_trefoil(M: int = 199, circumradius: float = 0.3, defect_deg: float = 240.0, K: int = 18):
    """An M-tube on a trefoil whose ends match with a cyclic shift: one strip for the whole knot.

    The trefoil's control points are stretched along z until the defect angle of
    the directrix is ``defect_deg`` (bisection on the stretch, as Maekawa and Scholz
    close a torus by its aspect ratio). At 240 degrees a triangle's last cross-section
    meets its first with shift 2 and the three strips are one (the lamp of Fig. 1).

    Returns
    -------
    ctubes.Tube
        ``meta["z_stretch"]`` holds the stretch found.

    Examples
    --------
    >>> from ctubes.core.metrics import closure_report
    >>> tube = closing_trefoil(M=91)
    >>> rep = closure_report(tube.vertices)
    >>> rep["best_shift"], rep["closure_error"] < 1e-6
    (2, True)
    """
    Q = sample_curve("trefoil", K)
    target = np.radians(defect_deg)

    def directrix(z):
        return sample_spline(Q * np.array([1.0, 1.0, z]), M, closed=True)

    z = brentq(lambda z: defect_angle(directrix(z)) - target, 0.3, 3.0, xtol=1e-13)
    tube = build_tube(directrix(z), regular_polygon(3, circumradius))
    tube.meta["z_stretch"] = float(z)
    return tube
