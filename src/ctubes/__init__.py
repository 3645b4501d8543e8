"""ctubes: design, optimize and fabricate C-tubes, tubular structures of exactly developable strips.

The geometry core follows the C-Tubes paper (SIGGRAPH 2025): a directrix, a
generatrix, construction-plane normals and an apex-locating function define the
gluing curves (Algorithm 1), and every quad of every strip is planar.

>>> import ctubes
>>> X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 199, closed=True)
>>> G0 = ctubes.place_generatrix(X, ctubes.regular_polygon(3, 0.3), plane_normals=ctubes.bisector_normals(X))
>>> vertices = ctubes.construct(X, G0)
>>> ctubes.max_quad_nonplanarity(vertices) < 1e-10
True
"""

from ctubes import _compat, _jax  # noqa: F401  (_jax: float64, compilation cache: must come first)
from ctubes.core.construction import construct, construct_jax
from ctubes.core.curves import CURVES, load_polyline, sample_curve
from ctubes.core.generatrix import place_generatrix, regular_polygon
from ctubes.core.metrics import (
    closure_chamfer,
    closure_exact,
    closure_report,
    max_quad_nonplanarity,
    quad_nonplanarity,
    strip_faces,
    strips,
)
from ctubes.core.mtube import bisector_normals, defect_angle, is_closed, transport
from ctubes.core.spline import sample_spline, sampling_matrix
from ctubes.core.tube import Tube, build_tube
from ctubes.errors import CTubeError, DegenerateConstructionError, InvalidInputError
from ctubes.viz.snapshot import install_notebook_display

install_notebook_display()  # tubes show themselves in 3D in Jupyter
_compat.install()  # old import paths (ctubes.construction, ctubes.run, ...) for one release

__version__ = "0.1.0"


def __getattr__(name: str):
    # ``ctubes.sweep`` is imported on first use: ``import ctubes`` stays free of the sweep machinery (and Dask).
    if name == "sweep":
        from ctubes.runs.sweep import sweep

        return sweep
    raise AttributeError(f"module 'ctubes' has no attribute {name!r}")


__all__ = [
    "CURVES",
    "CTubeError",
    "DegenerateConstructionError",
    "InvalidInputError",
    "Tube",
    "bisector_normals",
    "build_tube",
    "closure_chamfer",
    "closure_exact",
    "closure_report",
    "construct",
    "construct_jax",
    "defect_angle",
    "is_closed",
    "load_polyline",
    "max_quad_nonplanarity",
    "place_generatrix",
    "quad_nonplanarity",
    "regular_polygon",
    "sample_curve",
    "sample_spline",
    "sampling_matrix",
    "strip_faces",
    "strips",
    "sweep",
    "transport",
    "__version__",
]
