"""Tube parameters: the variables of Algorithm 2 gathered in one JSON-able dataclass."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ctubes._validate import as_float_array
from ctubes.core.curves import CURVES, sample_curve
from ctubes.core.spline import sampling_matrix
from ctubes.core.tube import Tube, build_tube
from ctubes.errors import InvalidInputError

__all__ = ["TubeParams"]


@dataclass
class TubeParams:
    """Everything that defines a C-tube through Algorithm 2.

    Attributes
    ----------
    control_points : (K, 3) float array
        Spline control points ``Q`` of the directrix (section 4.2).
    closed : bool
        Periodic spline (closed directrix, whose last sample repeats the first) or natural spline.
    M : int
        Number of directrix samples.
    profile : (N, 2) or (N, 3) float array
        Generatrix in the frame of the first directrix edge (see :func:`ctubes.place_generatrix`).
    closed_generatrix : bool
        N strips if True, N - 1 if False.
    plane_normals : (M, 3) or (M, N, 3) float array or None
        Construction-plane normals (free vectors); None means the M-tube's bisecting planes.
    apex : (M,) float array or None
        Apex-locating values; None means ones.
    theta : float
        Rotation of the generatrix about the first edge, radians.
    scale : float
        Scale of the generatrix.

    Examples
    --------
    >>> from ctubes import regular_polygon
    >>> p = TubeParams.from_curve("trefoil", 18, 199, regular_polygon(3, 0.3))
    >>> p.directrix().shape, p.K, p.N
    ((199, 3), 18, 3)
    >>> TubeParams.from_dict(p.to_dict()) == p
    True
    """

    control_points: np.ndarray
    closed: bool
    M: int
    profile: np.ndarray
    closed_generatrix: bool = True
    plane_normals: np.ndarray | None = None
    apex: np.ndarray | None = None
    theta: float = 0.0
    scale: float = 1.0

    def __post_init__(self):
        self.closed = bool(self.closed)
        if int(self.M) != self.M or self.M < 3:
            raise InvalidInputError(f"M: expected an integer >= 3, received {self.M!r}")
        self.M = int(self.M)
        self.control_points = as_float_array("control_points", self.control_points, ("K", 3),
                                             min_sizes={0: 3 if self.closed else 2})
        prof = np.asarray(self.profile, dtype=float)
        if prof.ndim != 2 or prof.shape[1] not in (2, 3) or prof.shape[0] < 2:
            raise InvalidInputError(f"profile: expected shape (N, 2) or (N, 3) with N >= 2, received {prof.shape}")
        self.profile = as_float_array("profile", prof, prof.shape)
        self.closed_generatrix = bool(self.closed_generatrix)
        M, N = self.M, self.profile.shape[0]
        if self.plane_normals is not None:
            P = np.asarray(self.plane_normals, dtype=float)
            if P.shape not in {(M, 3), (M, N, 3)}:
                raise InvalidInputError(f"plane_normals: expected shape ({M}, 3) or ({M}, {N}, 3), "
                                        f"received {P.shape}")
            self.plane_normals = as_float_array("plane_normals", P, P.shape)
        if self.apex is not None:
            self.apex = as_float_array("apex", self.apex, (M,))
        for name in ("theta", "scale"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise InvalidInputError(f"{name}: expected a number, received {value!r}") from None
            if not np.isfinite(value):
                raise InvalidInputError(f"{name}: expected a finite number, received {value!r}")
            setattr(self, name, value)
        if self.scale == 0.0:
            raise InvalidInputError("scale: expected a non-zero factor, received 0.0")

    # -- shapes ---------------------------------------------------------------------------------------------
    @property
    def K(self) -> int:
        return self.control_points.shape[0]

    @property
    def N(self) -> int:
        return self.profile.shape[0]

    # -- construction ---------------------------------------------------------------------------------------
    def directrix(self) -> np.ndarray:
        """(M, 3) float array: the spline through the control points sampled at ``t_j = j / (M - 1)``."""
        return sampling_matrix(self.K, self.M, self.closed) @ self.control_points

    def tube(self) -> Tube:
        """Construct the tube (Algorithm 1) with validation; see :func:`ctubes.build_tube`."""
        return build_tube(self.directrix(), self.profile, plane_normals=self.plane_normals, apex=self.apex,
                          theta=self.theta, scale=self.scale, closed_generatrix=self.closed_generatrix)

    def replace(self, **changes) -> TubeParams:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    # -- serialization --------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-able dict; floats are written with ``repr`` precision, so the round trip is exact."""
        def arr(a):
            return None if a is None else np.asarray(a, dtype=float).tolist()

        return {
            "control_points": arr(self.control_points),
            "closed": self.closed,
            "M": self.M,
            "profile": arr(self.profile),
            "closed_generatrix": self.closed_generatrix,
            "plane_normals": arr(self.plane_normals),
            "apex": arr(self.apex),
            "theta": float(self.theta),
            "scale": float(self.scale),
        }

    @classmethod
    def from_dict(cls, data: dict) -> TubeParams:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(data, dict):
            raise InvalidInputError(f"params: expected a dict, received {type(data).__name__}")
        missing = {"control_points", "closed", "M", "profile"} - set(data)
        if missing:
            raise InvalidInputError(f"params: missing key(s) {sorted(missing)}")
        unknown = set(data) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise InvalidInputError(f"params: unknown key(s) {sorted(unknown)}")
        return cls(**data)

    @classmethod
    def from_curve(cls, name: str, K: int, M: int, profile, **kwargs) -> TubeParams:
        """Control points sampled from a built-in curve (:data:`ctubes.CURVES`).

        ``kwargs`` holds the curve's parameters (e.g. ``minor_radius``) and any other field
        of :class:`TubeParams`.
        """
        if name not in CURVES:
            raise InvalidInputError(f"curve: unknown curve {name!r}; expected one of {sorted(CURVES)}")
        fields = {f.name for f in dataclasses.fields(cls)}
        curve_params = {k: v for k, v in kwargs.items() if k not in fields}
        own = {k: v for k, v in kwargs.items() if k in fields}
        Q = sample_curve(name, K, **curve_params)
        return cls(control_points=Q, closed=CURVES[name].closed, M=M, profile=profile, **own)

    def __eq__(self, other) -> bool:
        if not isinstance(other, TubeParams):
            return NotImplemented
        a, b = self.to_dict(), other.to_dict()
        return a == b
