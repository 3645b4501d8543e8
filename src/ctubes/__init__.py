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

from ctubes import _compat
from ctubes._display import register_html
from ctubes._lazy import lazy_attributes

__version__ = "0.1.0"

_compat.install()  # old import paths (ctubes.construction, ctubes.run, ...) for one release

# The public API, imported on first use (PEP 562): `import ctubes` and the `ctubes` command start without JAX.
_API = {
    "construct": "ctubes.core.construction", "construct_jax": "ctubes.core.construction",
    "CURVES": "ctubes.core.curves", "load_polyline": "ctubes.core.curves", "sample_curve": "ctubes.core.curves",
    "place_generatrix": "ctubes.core.generatrix", "regular_polygon": "ctubes.core.generatrix",
    "closure_chamfer": "ctubes.core.metrics", "closure_exact": "ctubes.core.metrics",
    "closure_report": "ctubes.core.metrics", "max_quad_nonplanarity": "ctubes.core.metrics",
    "quad_nonplanarity": "ctubes.core.metrics", "strip_faces": "ctubes.core.metrics", "strips": "ctubes.core.metrics",
    "bisector_normals": "ctubes.core.mtube", "defect_angle": "ctubes.core.mtube", "is_closed": "ctubes.core.mtube",
    "transport": "ctubes.core.mtube",
    "sample_spline": "ctubes.core.spline", "sampling_matrix": "ctubes.core.spline",
    "Tube": "ctubes.core.tube", "build_tube": "ctubes.core.tube",
    "CTubeError": "ctubes.errors", "DegenerateConstructionError": "ctubes.errors",
    "InvalidInputError": "ctubes.errors",
    "sweep": "ctubes.runs.sweep",
}


# Tubes show themselves in 3D in Jupyter, however they were made (ctubes.core.tube.build_tube too).
register_html("ctubes.viz.snapshot", "notebook_html")

__getattr__, __dir__ = lazy_attributes(globals(), _API)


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
