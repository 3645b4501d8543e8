"""The explorer's design: every value a control in the page can change.

:class:`ExplorerDesign` is an immutable snapshot, so undo and redo are a list of
snapshots and a change is ``design.replace(field=value)``. It converts to and
from the optimizer's :class:`ctubes.optimize.TubeParams` when that package is
present, and to a plain dict otherwise. Its :attr:`ExplorerDesign.kind` is ``"tube"``
(a polygon generatrix), ``"line_network"`` (``edges`` on the vertices ``profile_points``,
Fig. 20) or ``"cone_net"`` (``cone_apices`` and ``cone_lengths``, Appendix D).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ctubes.core.curves import CURVES, sample_curve
from ctubes.core.spline import sampling_matrix
from ctubes.errors import FeatureUnavailableError, InvalidInputError, TubeNetworkDesignError

__all__ = [
    "APEX_MODES", "check_design", "example_design", "ExplorerDesign", "from_tube_params", "KINDS", "LIMITS",
    "NORMAL_MODES", "page_params", "profile_radius", "resample_along", "resample_control_points", "SYMMETRIES",
    "TubeNetworkDesignError", "with_K", "with_M", "with_sides",
]

KINDS = ("tube", "line_network", "cone_net")

APEX_MODES = ("ones", "constant", "custom")
NORMAL_MODES = ("bisector", "custom")
SYMMETRIES = ("none", "rotation", "mirror")
#: Limits the page enforces; a value outside raises :class:`InvalidInputError` naming the field.
LIMITS = {
    "M": (8, 5000),
    "K": (3, 200),
    "sides": (2, 24),
    "radius": (1e-6, 1e6),
    "apex_value": (-10.0, 10.0),
    "symmetry_order": (2, 24),
    "max_iterations": (0, 1_000_000),
}


def _frozen(a, dtype=float) -> np.ndarray | None:
    if a is None:
        return None
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class ExplorerDesign:
    """One state of the page.

    Attributes
    ----------
    control_points : (K, 3) float array
        Spline control points of the directrix.
    closed : bool
        Closed (periodic) directrix.
    M : int
        Directrix samples.
    sides : int
        Vertices of the regular-polygon generatrix (2 gives an open generatrix, one strip).
    radius : float
        Circumradius of the generatrix.
    theta : float
        Rotation of the generatrix about the first edge, degrees.
    apex_mode : str
        ``"ones"`` (cylinders, an M-tube), ``"constant"`` (every ``a_j = apex_value``) or
        ``"custom"`` (the array ``apex``, e.g. from an optimization).
    normal_mode : str
        ``"bisector"`` or ``"custom"`` (the array ``plane_normals``).
    symmetry : str
        ``"none"``, ``"rotation"`` (order ``symmetry_order`` about ``symmetry_axis`` through
        ``symmetry_center``) or ``"mirror"`` (the plane through ``symmetry_center`` normal to ``mirror_normal``).
    weights : dict
        Objective-term weights by term name.
    term_args : dict
        The page's arguments of the terms, ``{term: {arg: value}}`` (the "<term> args" boxes); they
        override the stage's arguments of the same term.
    stage : str
        Name of the optimization stage to run.
    max_iterations : int
        The stage's L-BFGS iteration limit (the page's "max iterations" box).
    profile_points : (N, 2) or (N, 3) float array, optional
        A profile that is not a regular polygon (from a design file), scaled so that its mean
        circumradius is ``radius``; None for the regular polygon of ``sides``.
    profile_closed : bool
        Whether ``profile_points`` is a closed cross-section (for a double cone-net: whether its
        generatrix is closed).
    edges : (E, 2) int array, optional
        A line-network generatrix (Fig. 20): the graph on the vertices ``profile_points``; edge ``e``
        sweeps strip ``e``. None for a polygon.
    network_preset : dict, optional
        The preset the graph came from, ``{"preset": "hollow_beam", "outer", "inner", "supports", "phase"}``
        (``phase`` in degrees, 0 for the preset's default); changing ``sides`` rebuilds it.
    cone_apices : (N, 4) float array, optional
        A double cone-net (Appendix D): the support-strip apices as homogeneous points (``w = 0`` at infinity).
    cone_lengths : (N,) float array, optional
        The cone-net's signed distances of the first cross-section from ``X_0`` along the axes, scaled so
        that their mean magnitude is ``radius``.
    """

    control_points: np.ndarray
    closed: bool = True
    M: int = 200
    sides: int = 3
    radius: float = 0.3
    theta: float = 0.0
    apex_mode: str = "ones"
    apex_value: float = 1.0
    normal_mode: str = "bisector"
    apex: np.ndarray | None = None
    plane_normals: np.ndarray | None = None
    symmetry: str = "none"
    symmetry_order: int = 3
    symmetry_axis: tuple = (0.0, 0.0, 1.0)
    symmetry_center: tuple = (0.0, 0.0, 0.0)
    mirror_normal: tuple = (1.0, 0.0, 0.0)
    weights: dict = field(default_factory=dict)
    term_args: dict = field(default_factory=dict)
    stage: str = "closure"
    max_iterations: int = 200
    name: str = "design"
    profile_points: np.ndarray | None = None
    profile_closed: bool = True
    edges: np.ndarray | None = None
    network_preset: dict | None = None
    cone_apices: np.ndarray | None = None
    cone_lengths: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "profile_points", _frozen(self.profile_points))
        object.__setattr__(self, "edges", _frozen(self.edges, np.int64))
        object.__setattr__(self, "network_preset", None if self.network_preset is None else dict(self.network_preset))
        object.__setattr__(self, "cone_apices", _frozen(self.cone_apices))
        object.__setattr__(self, "cone_lengths", _frozen(self.cone_lengths))
        object.__setattr__(self, "control_points", _frozen(self.control_points))
        object.__setattr__(self, "apex", _frozen(self.apex))
        object.__setattr__(self, "plane_normals", _frozen(self.plane_normals))
        object.__setattr__(self, "weights", dict(self.weights))
        object.__setattr__(self, "term_args", {k: dict(v) for k, v in self.term_args.items()})
        for name in ("symmetry_axis", "symmetry_center", "mirror_normal"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))

    @property
    def K(self) -> int:
        return int(self.control_points.shape[0])

    @property
    def kind(self) -> str:
        """``"line_network"`` (a graph generatrix), ``"cone_net"`` (a double cone-net) or ``"tube"``."""
        if self.edges is not None:
            return "line_network"
        if self.cone_apices is not None:
            return "cone_net"
        return "tube"

    @property
    def sides_shown(self) -> int:
        """The value of the page's ``sides`` control: the preset's polygon sides for a preset network, else N."""
        return int(self.sides) if self.network_preset is not None else self.N

    def cone_net_lengths(self) -> np.ndarray:
        """(N,) float array: ``cone_lengths`` scaled so that their mean magnitude is ``radius``."""
        L = np.asarray(self.cone_lengths)
        return L * (self.radius / float(np.abs(L).mean()))

    def replace(self, **changes) -> ExplorerDesign:
        """A copy with ``changes`` applied and checked (see :func:`check_design`)."""
        new = dataclasses.replace(self, **changes)
        check_design(new)
        return new

    def profile(self) -> np.ndarray:
        """(N, 2) or (N, 3) float array: the generatrix profile (a regular polygon, a segment for ``sides == 2``,
        or ``profile_points`` scaled to ``radius``)."""
        if self.profile_points is not None:
            P = np.asarray(self.profile_points)
            return P * (self.radius / profile_radius(P))
        if self.sides == 2:
            return np.array([[self.radius, 0.0], [-self.radius, 0.0]])
        angles = 2 * np.pi * np.arange(self.sides) / self.sides
        return self.radius * np.c_[np.cos(angles), np.sin(angles)]

    @property
    def closed_generatrix(self) -> bool:
        """Whether the strips close around (False for a line network: its strips are the graph's edges)."""
        if self.edges is not None:
            return False
        if self.profile_points is not None or self.cone_apices is not None:
            return bool(self.profile_closed)
        return self.sides >= 3

    @property
    def N(self) -> int:
        if self.cone_apices is not None:
            return len(self.cone_apices)
        return len(self.profile_points) if self.profile_points is not None else int(self.sides)

    def directrix(self) -> np.ndarray:
        """(M, 3) float array: spline samples of the control points."""
        return sampling_matrix(self.K, self.M, self.closed) @ self.control_points

    def apex_values(self) -> np.ndarray:
        """(M,) float array for the current apex mode."""
        if self.apex_mode == "custom" and self.apex is not None:
            return np.asarray(self.apex)
        value = self.apex_value if self.apex_mode == "constant" else 1.0
        return np.full(self.M, float(value))

    def symmetry_args(self) -> dict:
        """Keyword arguments for :mod:`ctubes.explorer.symmetry` (kind, order, axis, center, plane_normal)."""
        return {"kind": self.symmetry, "order": int(self.symmetry_order), "axis": self.symmetry_axis,
                "center": self.symmetry_center, "plane_normal": self.mirror_normal}

    def equal(self, other: ExplorerDesign) -> bool:
        """Exact equality, arrays included (dataclass ``==`` is ambiguous for arrays)."""
        if not isinstance(other, ExplorerDesign):
            return False
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None or a.shape != b.shape or not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True


def profile_radius(points) -> float:
    """Mean distance of a profile's vertices from its origin, in the profile plane (the first two coordinates)."""
    return float(np.linalg.norm(np.asarray(points, dtype=float)[:, :2], axis=1).mean())


def check_design(d: ExplorerDesign) -> None:
    """Raise :class:`InvalidInputError` naming the first field that is out of range."""
    Q = d.control_points
    if Q.ndim != 2 or Q.shape[1] != 3:
        raise InvalidInputError(f"control_points: expected shape (K, 3), received {Q.shape}")
    if not np.isfinite(Q).all():
        raise InvalidInputError("control_points: expected finite coordinates, received NaN or inf")
    lo_k = 3 if d.closed else 2
    if not lo_k <= d.K <= LIMITS["K"][1]:
        raise InvalidInputError(f"K: expected {lo_k} <= K <= {LIMITS['K'][1]} control points, received {d.K}")
    for name in ("M", "sides", "symmetry_order", "max_iterations"):
        value = getattr(d, name)
        lo, hi = LIMITS[name]
        if isinstance(value, bool) or int(value) != value or not lo <= value <= hi:
            raise InvalidInputError(f"{name}: expected an integer in [{lo}, {hi}], received {value!r}")
    for name in ("radius", "apex_value"):
        value = getattr(d, name)
        lo, hi = LIMITS[name]
        if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
            raise InvalidInputError(f"{name}: expected a number in [{lo:g}, {hi:g}], received {value!r}")
    if not math.isfinite(d.theta):
        raise InvalidInputError(f"theta: expected a finite angle in degrees, received {d.theta!r}")
    if d.apex_mode not in APEX_MODES:
        raise InvalidInputError(f"apex_mode: expected one of {APEX_MODES}, received {d.apex_mode!r}")
    if d.normal_mode not in NORMAL_MODES:
        raise InvalidInputError(f"normal_mode: expected one of {NORMAL_MODES}, received {d.normal_mode!r}")
    if d.symmetry not in SYMMETRIES:
        raise InvalidInputError(f"symmetry: expected one of {SYMMETRIES}, received {d.symmetry!r}")
    if d.apex_mode == "custom" and (d.apex is None or d.apex.shape != (d.M,)):
        shape = None if d.apex is None else d.apex.shape
        raise InvalidInputError(f"apex: custom apex mode needs an array of shape ({d.M},), received {shape}")
    if d.profile_points is not None:
        pp = d.profile_points
        if pp.ndim != 2 or pp.shape[1] not in (2, 3) or pp.shape[0] < 2 or not np.isfinite(pp).all() or \
                profile_radius(pp) <= 0:
            raise InvalidInputError(f"profile_points: expected finite (N, 2) or (N, 3) points with N >= 2 around "
                                    f"the origin, received shape {pp.shape}")
    if d.normal_mode == "custom":
        P = d.plane_normals
        N = d.N
        if P is None or P.shape not in {(d.M, 3), (d.M, N, 3)}:
            raise InvalidInputError(f"plane_normals: custom normal mode needs shape ({d.M}, 3) or ({d.M}, {N}, 3), "
                                    f"received {None if P is None else P.shape}")
    _check_features(d)
    for name in ("symmetry_axis", "symmetry_center", "mirror_normal"):
        v = np.asarray(getattr(d, name))
        if v.shape != (3,) or not np.isfinite(v).all() or (name != "symmetry_center" and not np.any(v)):
            raise InvalidInputError(f"{name}: expected a finite 3-vector{'' if name == 'symmetry_center' else ' != 0'}"
                                    f", received {getattr(d, name)!r}")
    for key, args in d.term_args.items():
        if not isinstance(args, dict):
            raise InvalidInputError(f"term_args[{key!r}]: expected a table of arguments, received {args!r}")
    for key, w in d.weights.items():
        if not (isinstance(w, int | float) and math.isfinite(w) and w >= 0):
            raise InvalidInputError(f"weights[{key!r}]: expected a finite weight >= 0, received {w!r}")


def _check_features(d: ExplorerDesign) -> None:
    if d.edges is not None:
        if d.profile_points is None:
            raise InvalidInputError("edges: a line-network generatrix needs its vertices in profile_points, "
                                    "received None")
        if d.cone_apices is not None:
            raise InvalidInputError("cone_apices: not available with a line-network generatrix (edges)")
        from ctubes.variants.line_network import validate_edges

        validate_edges(d.edges, len(d.profile_points))
    if d.network_preset is not None and d.network_preset.get("preset") != "hollow_beam":
        raise InvalidInputError(f"network_preset: expected {{'preset': 'hollow_beam', ...}}, "
                                f"received {d.network_preset!r}")
    if (d.cone_apices is None) != (d.cone_lengths is None):
        raise InvalidInputError("cone_apices, cone_lengths: a double cone-net needs both, received one")
    if d.cone_apices is not None:
        A, L = d.cone_apices, d.cone_lengths
        if A.ndim != 2 or A.shape[1] != 4 or len(A) < 2 or not np.isfinite(A).all():
            raise InvalidInputError(f"cone_apices: expected finite homogeneous points of shape (N, 4) with N >= 2, "
                                    f"received shape {A.shape}")
        if L.shape != (len(A),) or not np.isfinite(L).all() or (L == 0).any():
            raise InvalidInputError(f"cone_lengths: expected {len(A)} finite non-zero lengths (one per apex), "
                                    f"received {L.tolist()}")
        if d.normal_mode != "bisector":
            raise InvalidInputError(f"normal_mode: a double cone-net takes its planes from the apices (expected "
                                    f"'bisector'), received {d.normal_mode!r}")


def with_sides(d: ExplorerDesign, sides: int) -> ExplorerDesign:
    """Change the ``sides`` control: a regular polygon, or a new hollow-beam preset for a preset line network.

    Raises
    ------
    InvalidInputError
        For a line network given by points and edges, or a double cone-net (their N is fixed by the design).

    Examples
    --------
    >>> from ctubes.variants.line_network import hollow_beam_profile
    >>> P, E = hollow_beam_profile(4, 0.3, 0.18)
    >>> beam = example_design("helix", K=8, M=40).replace(
    ...     profile_points=P, profile_closed=False, edges=E, radius=0.24, sides=4,
    ...     network_preset={"preset": "hollow_beam", "outer": 0.3, "inner": 0.18, "supports": "radial", "phase": 0.0})
    >>> hexagon = with_sides(beam, 6)
    >>> hexagon.N, len(hexagon.edges), hexagon.kind
    (12, 18, 'line_network')
    """
    sides = check_limit("sides", sides)
    if d.network_preset is not None:
        from ctubes.variants.line_network import hollow_beam_profile

        p = d.network_preset
        phase = None if float(p.get("phase", 0.0)) == 0.0 else float(np.radians(p["phase"]))
        P, E = hollow_beam_profile(sides, float(p["outer"]), float(p["inner"]), p.get("supports", "radial"), phase)
        return d.replace(sides=sides, profile_points=P, edges=E)
    if d.edges is not None:
        raise InvalidInputError(f"sides: this line-network generatrix is given by points and edges, it has no "
                                f"sides to change (received {sides})")
    if d.cone_apices is not None:
        raise InvalidInputError(f"sides: a double cone-net has one generatrix vertex per apex (N = {d.N}); change "
                                f"[cone_net] apices in the design file instead (received {sides})")
    return d.replace(sides=sides, profile_points=None)


def resample_control_points(control_points, closed: bool, K: int) -> np.ndarray:
    """Sample the spline through ``control_points`` at ``K`` new control-point parameters.

    Parameters
    ----------
    control_points : (K0, 3) float array
    closed : bool
    K : int

    Returns
    -------
    (K, 3) float array

    Examples
    --------
    >>> Q = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    >>> resample_control_points(Q, False, 5)[:, 0].round(6).tolist()
    [0.0, 0.5, 1.0, 1.5, 2.0]
    """
    Q = np.asarray(control_points, dtype=float)
    K0 = Q.shape[0]
    if closed:
        # Periodic samples at t = k / K: sample densely on a grid that contains them.
        fine = sampling_matrix(K0, K + 1, True) @ Q
        return fine[:K]
    return sampling_matrix(K0, K, False) @ Q


def resample_along(values, M: int) -> np.ndarray | None:
    """Linear resampling of per-sample arrays ``(M0, ...)`` to ``M`` samples, by parameter t in [0, 1]."""
    if values is None:
        return None
    v = np.asarray(values, dtype=float)
    t0 = np.linspace(0.0, 1.0, v.shape[0])
    t = np.linspace(0.0, 1.0, M)
    flat = v.reshape(v.shape[0], -1)
    out = np.stack([np.interp(t, t0, flat[:, c]) for c in range(flat.shape[1])], axis=1)
    return out.reshape((M,) + v.shape[1:])


def check_limit(name: str, value, lo: int | None = None) -> int:
    """``value`` as an integer within ``LIMITS[name]`` (``lo`` overrides the lower end), checked before anything
    of that size is allocated: a typed 1000000000 must be refused, not resampled (issue 13 bug A).

    >>> check_limit("K", 12.0)
    12
    >>> check_limit("K", 1e9)
    Traceback (most recent call last):
    ...
    ctubes.errors.InvalidInputError: K: expected an integer in [3, 200], received 1000000000.0
    """
    lo_default, hi = LIMITS[name]
    lo = lo_default if lo is None else lo
    ok = not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating) and \
        math.isfinite(value) and int(value) == value and lo <= value <= hi
    if not ok:
        raise InvalidInputError(f"{name}: expected an integer in [{lo}, {hi}], received {value!r}")
    return int(value)


def number_value(value) -> float:
    """A number box's value as a float (a non-numeric value is refused like an out-of-range one)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InvalidInputError(f"expected a number, received {value!r}")
    return float(value)


def with_K(d: ExplorerDesign, K: int) -> ExplorerDesign:
    """Change the number of control points, keeping the curve's shape (K is range-checked first)."""
    K = check_limit("K", K, 3 if d.closed else 2)
    return d.replace(control_points=resample_control_points(d.control_points, d.closed, K))


def with_M(d: ExplorerDesign, M: int) -> ExplorerDesign:
    """Change the number of samples, resampling custom apex and normals."""
    M = check_limit("M", M)
    return d.replace(M=M, apex=resample_along(d.apex, M), plane_normals=resample_along(d.plane_normals, M))


def example_design(name: str = "trefoil", K: int = 12, M: int = 200, sides: int = 3, radius: float | None = None,
                   **curve_params) -> ExplorerDesign:
    """A design whose control points sample one of :data:`ctubes.core.curves.CURVES`.

    Examples
    --------
    >>> d = example_design("trefoil", K=12, M=100)
    >>> d.control_points.shape, d.closed, d.directrix().shape
    ((12, 3), True, (100, 3))
    """
    if name not in CURVES:
        raise InvalidInputError(f"example: expected one of {sorted(CURVES)}, received {name!r}")
    Q = np.asarray(sample_curve(name, K, **curve_params), dtype=float)
    closed = CURVES[name].closed
    if radius is None:
        radius = 0.04 * float(np.linalg.norm(np.ptp(Q, axis=0)))
    return ExplorerDesign(control_points=Q, closed=closed, M=M, sides=sides, radius=radius, name=name)


def page_params(design: ExplorerDesign):
    """The :class:`ctubes.optimize.TubeParams` of the page's state ``design`` (what Optimize starts from).

    A saved page goes through the one design conversion, :func:`ctubes.design.tube_params`, and gives
    the same variables (its ``[state]`` holds these).

    Raises
    ------
    FeatureUnavailableError
        ``ctubes.optimize`` is missing.
    """
    try:
        from ctubes.optimize.params import TubeParams
    except ImportError as exc:
        raise FeatureUnavailableError(f"optimization is not available: {exc}") from None
    normals = np.asarray(design.plane_normals) if design.normal_mode == "custom" else None
    apex = None if design.apex_mode == "ones" else design.apex_values()
    return TubeParams(control_points=np.array(design.control_points), closed=bool(design.closed), M=int(design.M),
                      profile=design.profile(), closed_generatrix=design.closed_generatrix, plane_normals=normals,
                      apex=None if apex is None else np.array(apex), theta=float(np.radians(design.theta)),
                      scale=1.0)


def from_tube_params(params, like: ExplorerDesign) -> ExplorerDesign:
    """The explorer design of optimized ``params``, keeping ``like``'s page settings.

    ``scale`` is folded into the generatrix radius; custom normals and apex switch
    their modes to ``"custom"``.
    """
    changes = {"control_points": np.asarray(params.control_points, dtype=float), "closed": bool(params.closed),
               "M": int(params.M), "theta": float(np.degrees(params.theta)),
               "radius": float(like.radius * params.scale)}
    if params.plane_normals is not None:
        changes.update(normal_mode="custom", plane_normals=np.asarray(params.plane_normals, dtype=float))
    if params.apex is not None:
        changes.update(apex_mode="custom", apex=np.asarray(params.apex, dtype=float))
    return like.replace(**changes)
