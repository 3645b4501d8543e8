"""The one registry of named curves (:data:`CURVES`), their sampling, and polyline loading.

A design file's ``directrix.curve``, :func:`sample_curve`, ``TubeParams.from_curve`` and the explorer
all name curves from :data:`CURVES`. Every curve maps ``t`` in ``[0, 1]`` to points ``(n, 3)``; closed
curves satisfy ``curve(0) == curve(1)``. The knots, helix and conics (:mod:`ctubes.core.parametric`)
trace with ``jax.numpy`` when given a JAX array (``differentiable``: the smooth construction takes
their derivatives with ``jax.jacfwd``) and sample with numpy; the gallery's own shapes
(:mod:`ctubes.core.gallery_curves`) are plain numpy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ctubes import _jax  # noqa: F401  (float64)
from ctubes.core.gallery_curves import bridge, enneper_boundary, klein_bottle, zigzag_trefoil
from ctubes.core.parametric import TAU, circle, ellipse, figure_eight, helix, torus_knot, trefoil
from ctubes.errors import InvalidInputError

__all__ = [
    "CURVES", "TAU", "CurveSpec", "circle", "curve_function", "ellipse", "figure_eight", "helix", "load_polyline",
    "sample_curve", "torus_knot", "trefoil",
]


@dataclass(frozen=True)
class CurveSpec:
    """A named curve: its function, whether it is closed, and its parameters' defaults.

    ``differentiable`` is True when ``function`` traces with ``jax.numpy`` (``jax.jacfwd`` works on it).
    """

    function: Callable
    closed: bool
    defaults: dict
    differentiable: bool = True


CURVES: dict[str, CurveSpec] = {
    "trefoil": CurveSpec(trefoil, True, {}),
    "figure_eight": CurveSpec(figure_eight, True, {}),
    "torus_knot": CurveSpec(torus_knot, True, {"p": 2, "q": 3, "major_radius": 1.0, "minor_radius": 0.3}),
    "helix": CurveSpec(helix, False, {"radius": 1.0, "pitch": 0.5, "turns": 2.0}),
    "circle": CurveSpec(circle, True, {"radius": 1.0}),
    "ellipse": CurveSpec(ellipse, True, {"a": 1.5, "b": 1.0}),
    # The gallery's shapes (numpy, see ctubes.core.gallery_curves).
    "zigzag_trefoil": CurveSpec(zigzag_trefoil, True, {"amplitude": 0.35, "teeth": 12}, differentiable=False),
    "enneper_boundary": CurveSpec(enneper_boundary, True, {"radius": 1.2}, differentiable=False),
    "klein_bottle": CurveSpec(klein_bottle, False, {"trim": 0.04}, differentiable=False),
    "bridge": CurveSpec(bridge, False, {"span": 0.8, "loop": 1.2, "offset": 0.25}, differentiable=False),
}


def curve_function(name: str, **params) -> tuple[Callable, bool]:
    """Return ``(f, closed)`` for a named curve, ``f(t)`` mapping ``(n,)`` parameters to ``(n, 3)``."""
    if name not in CURVES:
        raise InvalidInputError(f"curve: unknown curve {name!r}; expected one of {sorted(CURVES)}")
    spec = CURVES[name]
    unknown = set(params) - set(spec.defaults)
    if unknown:
        raise InvalidInputError(f"curve {name!r}: unknown parameter(s) {sorted(unknown)}; "
                                f"expected some of {sorted(spec.defaults) or 'none'}")
    kwargs = {**spec.defaults, **params}
    return (lambda t: spec.function(t, **kwargs)), spec.closed


def sample_curve(name: str, count: int, **params) -> np.ndarray:
    """Sample a named curve at ``count`` equispaced parameters.

    For a closed curve the samples exclude ``t = 1`` (it repeats ``t = 0``), which
    is what periodic spline control points want.

    Parameters
    ----------
    name : str
        One of ``CURVES``.
    count : int
        Number of samples.

    Returns
    -------
    (count, 3) float array

    Examples
    --------
    >>> Q = sample_curve("trefoil", 18)
    >>> Q.shape
    (18, 3)
    >>> [round(float(v), 6) + 0.0 for v in Q[0]]
    [3.0, 0.0, 0.0]
    """
    f, closed = curve_function(name, **params)
    t = np.arange(count) / count if closed else np.linspace(0.0, 1.0, count)
    return np.asarray(f(t), dtype=float)  # numpy throughout: no JAX dispatch or compile for a design's samples


def load_polyline(path) -> np.ndarray:
    """Read a polyline from OBJ (``v`` lines, ordered by ``l`` lines if present), CSV or ``.npy``.

    Returns
    -------
    (M, 3) float array
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"polyline file {str(path)!r} does not exist or is not a file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            pts = np.load(path, allow_pickle=False)
        elif suffix in {".csv", ".txt"}:
            text = path.read_text()
            rows = [r for r in text.splitlines() if r.strip() and not r.lstrip().startswith("#")]
            try:
                float(rows[0].replace(";", ",").split(",")[0])
            except ValueError:
                rows = rows[1:]  # header line
            pts = np.array([[float(v) for v in r.replace(";", ",").split(",")[:3]] for r in rows])
        elif suffix == ".obj":
            pts = _read_obj_polyline(path)
        else:
            raise InvalidInputError(f"polyline file {str(path)!r}: unsupported extension {suffix!r}; "
                                    "expected .obj, .csv or .npy")
    except (OSError, ValueError, IndexError) as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(f"polyline file {str(path)!r} could not be read: {exc}") from None
    pts = np.asarray(pts, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise InvalidInputError(f"polyline file {str(path)!r}: expected (M, 3) points with M >= 2, "
                                f"received shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise InvalidInputError(f"polyline file {str(path)!r}: contains NaN or inf")
    return pts


def _read_obj_polyline(path: Path) -> np.ndarray:
    verts, order = [], []
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            verts.append([float(v) for v in parts[1:4]])
        elif parts[0] == "l":
            idx = [int(p.split("/")[0]) for p in parts[1:]]
            idx = [k - 1 if k > 0 else len(verts) + k for k in idx]
            if order and order[-1] == idx[0]:
                idx = idx[1:]
            order.extend(idx)
    verts = np.array(verts, dtype=float)
    return verts[order] if order else verts
