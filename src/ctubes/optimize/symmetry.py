"""Symmetry by change of variables (section 4.2).

Only one fundamental piece of each variable is free; the other pieces are its
images under the symmetry. Each full array is ``full[f] = A[f] @ base[src[f]] + b[f]``
(points and vectors) or ``base[src[f]]``, ``1 / base[src[f]]`` or ``1`` (apex
values), with static index arrays built here once per stage.

Rotation (n-fold about an axis, closed directrix): control point ``k + p K/n`` is
the p-th rotation of control point ``k``, a rotation by ``2 pi p s / n`` for a step ``s``
coprime to ``n``. The step is a property of the curve, not of the group: a (2, 5) torus
knot is 5-fold symmetric, but the index shift ``K/5`` goes with a turn of 144 degrees
(``s = 2``), not 72. :func:`resolve` finds it from the initial control points; since the periodic spline commutes with
rotations and index shifts, the sampled directrix is n-fold symmetric when
``(M - 1) % n == 0``, and plane normal ``j + p (M-1)/n`` is the rotated normal ``j``.

Mirror (about a plane, directrix reversed by the mirror: ``X(1 - t) = H X(t)``):
control point ``K - 1 - k`` (open) or ``-k mod K`` (closed) is the mirror image of
``k``; normals map to ``-H P`` because the tangent reverses; the apex value of the
mirrored step is ``1 / a``, which puts the cone apex of the step at the mirror image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ctubes.errors import InvalidInputError

__all__ = [
    "apex_expansion", "APEX_IDENTITY", "APEX_INVERSE", "APEX_ONE", "check_symmetric_start", "control_point_expansion",
    "Expansion", "identity_expansion", "normal_expansion", "orient", "resolve", "START_TOLERANCE", "Symmetry",
    "symmetry_mismatch", "tied_last_expansion",
]

APEX_IDENTITY, APEX_INVERSE, APEX_ONE = 0, 1, 2

#: Largest :func:`symmetry_mismatch` of free initial control points that a run symmetrizes. A start
#: further off than this (2 % of the bounding-box diagonal) is not the declared curve made
#: symmetric but another curve, so the design is refused instead.
START_TOLERANCE = 0.02


@dataclass(frozen=True)
class Symmetry:
    """A symmetry imposed on the directrix, plane normals and apex values.

    Attributes
    ----------
    kind : str
        ``"rotation"`` (n-fold about ``axis`` through ``center``) or ``"mirror"`` (about the plane
        through ``center`` with normal ``plane_normal``).
    order : int
        n, for a rotation.
    step : int or None
        For a rotation: the index shift ``K/n`` of the control points goes with a turn of
        ``2 pi step / n`` (``step`` coprime to ``n``). None: found from the initial control points
        (:func:`resolve`); 1 for most curves, 2 for a (2, 5) torus knot.
    axis : (3,) float
    center : (3,) float
    plane_normal : (3,) float

    Notes
    -----
    With free control points the run starts from the fundamental piece of the initial ones and
    generates the rest, so a slightly asymmetric start is symmetrized; with a fixed directrix the
    directrix must already have the symmetry (checked). A rotation's sense is matched to the
    initial control points (the axis may be given either way round).

    Examples
    --------
    >>> s = Symmetry("rotation", order=3)
    >>> np.round(s.rotation_matrix(1) @ [1.0, 0, 0], 6).tolist()
    [-0.5, 0.866025, 0.0]
    """

    kind: str
    order: int = 2
    axis: tuple = (0.0, 0.0, 1.0)
    center: tuple = (0.0, 0.0, 0.0)
    plane_normal: tuple = (1.0, 0.0, 0.0)
    step: int | None = None

    def __post_init__(self):
        if self.kind not in ("rotation", "mirror"):
            raise InvalidInputError(f"symmetry.kind: expected 'rotation' or 'mirror', received {self.kind!r}")
        if int(self.order) != self.order or self.order < 2:
            raise InvalidInputError(f"symmetry.order: expected an integer >= 2, received {self.order!r}")
        object.__setattr__(self, "order", int(self.order))
        if self.step is not None:
            if (int(self.step) != self.step or not 1 <= self.step < self.order
                    or math.gcd(int(self.step), self.order) != 1):
                raise InvalidInputError(f"symmetry.step: expected an integer from 1 to {self.order - 1} with no "
                                        f"common factor with the order {self.order}, received {self.step!r}")
            object.__setattr__(self, "step", int(self.step))
        for name in ("axis", "center", "plane_normal"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.isfinite(v).all():
                raise InvalidInputError(f"symmetry.{name}: expected 3 finite numbers, received {getattr(self, name)!r}")
            if name != "center" and np.linalg.norm(v) == 0:
                raise InvalidInputError(f"symmetry.{name}: must not be the zero vector")
            object.__setattr__(self, name, tuple(float(x) for x in v))

    def rotation_matrix(self, power: int = 1) -> np.ndarray:
        """(3, 3) rotation by ``2 pi power step / order`` about ``axis`` (right-handed)."""
        u = np.asarray(self.axis) / np.linalg.norm(self.axis)
        angle = 2.0 * np.pi * power * (self.step or 1) / self.order
        Kx = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        return np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * (Kx @ Kx)

    def mirror_matrix(self) -> np.ndarray:
        """(3, 3) reflection ``I - 2 n n^T`` across the mirror plane."""
        n = np.asarray(self.plane_normal) / np.linalg.norm(self.plane_normal)
        return np.eye(3) - 2.0 * np.outer(n, n)

    def transform_points(self, points, power: int = 1) -> np.ndarray:
        """Apply one symmetry step (rotation power, or the mirror) to ``points (..., 3)``."""
        c = np.asarray(self.center)
        A = self.rotation_matrix(power) if self.kind == "rotation" else self.mirror_matrix()
        return (np.asarray(points, dtype=float) - c) @ A.T + c

    def flipped(self) -> Symmetry:
        """The same rotation group, turning the other way (axis negated)."""
        return Symmetry(self.kind, self.order, tuple(-np.asarray(self.axis)), self.center, self.plane_normal,
                        self.step)

    def with_step(self, step: int) -> Symmetry:
        """The same rotation group with another step (see ``step``)."""
        return Symmetry(self.kind, self.order, self.axis, self.center, self.plane_normal, step)

    def to_dict(self) -> dict:
        d = {"kind": self.kind, "order": self.order, "axis": list(self.axis), "center": list(self.center),
             "plane_normal": list(self.plane_normal)}
        if self.step is not None:
            d["step"] = self.step
        return d

    @classmethod
    def from_dict(cls, data: dict) -> Symmetry:
        return cls(**data)


@dataclass(frozen=True)
class Expansion:
    """Static map from a fundamental piece ``base`` to a full array.

    Attributes
    ----------
    src : (F,) int array
        Base row feeding each full row.
    rep : (B,) int array
        A full row that equals its base row (used to read initial values).
    mats : (F, 3, 3) float array or None
        Linear part for points and vectors (None: identity everywhere).
    offsets : (F, 3) float array or None
        Translation for points.
    modes : (F,) int array or None
        For apex values: identity, inverse or constant one.
    """

    src: np.ndarray
    rep: np.ndarray
    mats: np.ndarray | None = None
    offsets: np.ndarray | None = None
    modes: np.ndarray | None = None

    @property
    def base_size(self) -> int:
        return int(self.rep.shape[0])

    def base_row(self, full_index: int) -> int:
        F = self.src.shape[0]
        if not -F <= full_index < F:
            raise InvalidInputError(f"freeze: index {full_index} out of range for {F} rows")
        return int(self.src[full_index])

    def apply_numpy(self, base: np.ndarray) -> np.ndarray:
        """Expand with numpy (same result as the JAX path in the objective)."""
        b = np.asarray(base, dtype=float)[self.src]
        if self.modes is not None:
            return np.where(self.modes == APEX_INVERSE, 1.0 / np.where(b == 0, 1.0, b),
                            np.where(self.modes == APEX_ONE, 1.0, b))
        if self.mats is not None:
            b = np.einsum("fab,f...b->f...a", self.mats, b)
            if self.offsets is not None:
                b = b + (self.offsets if b.ndim == 2 else self.offsets[:, None, :])
        return b


def identity_expansion(F: int) -> Expansion:
    idx = np.arange(F)
    return Expansion(idx, idx)


def tied_last_expansion(F: int, kind: str) -> Expansion:
    """Closed directrix without symmetry: the last row repeats the first (same vertex)."""
    src = np.r_[np.arange(F - 1), 0]
    return Expansion(src, np.arange(F - 1), modes=np.zeros(F, int) if kind == "scalar" else None)


def _from_lists(src, mats, offs, F_base, kind):
    src = np.asarray(src, dtype=int)
    rep = np.full(F_base, -1)
    ident = [np.allclose(m, np.eye(3)) and np.allclose(o, 0) for m, o in zip(mats, offs, strict=True)]
    for f in range(len(src) - 1, -1, -1):
        if ident[f]:
            rep[src[f]] = f
    rep = np.where(rep < 0, [np.flatnonzero(src == b)[0] for b in range(F_base)], rep)
    mats = np.asarray(mats, dtype=float)
    offs = np.asarray(offs, dtype=float) if kind == "point" else None
    return Expansion(src, rep, mats=mats, offsets=offs)


def control_point_expansion(sym: Symmetry | None, K: int, closed: bool) -> Expansion:
    """Expansion of the ``(K, 3)`` control points."""
    if sym is None:
        return identity_expansion(K)
    c = np.asarray(sym.center)
    eye = np.eye(3)
    if sym.kind == "rotation":
        n = sym.order
        if not closed:
            raise InvalidInputError("symmetry: a rotational symmetry needs a closed directrix")
        if K % n:
            raise InvalidInputError(f"symmetry: K={K} control points are not divisible by the order {n}")
        Kp = K // n
        src, mats, offs = [], [], []
        for p in range(n):
            R = sym.rotation_matrix(p)
            for k in range(Kp):
                src.append(k)
                mats.append(R)
                offs.append(c - R @ c)
        return _from_lists(src, mats, offs, Kp, "point")
    H = sym.mirror_matrix()
    nrm = np.asarray(sym.plane_normal) / np.linalg.norm(sym.plane_normal)
    Pr = eye - np.outer(nrm, nrm)
    if closed:
        if K % 2:
            raise InvalidInputError(f"symmetry: a mirrored closed directrix needs an even K, received K={K}")
        h = K // 2
        src = list(range(h + 1)) + [K - k for k in range(h + 1, K)]
        mats = [Pr] + [eye] * (h - 1) + [Pr] + [H] * (h - 1)
        return _from_lists(src, mats, [c - m @ c for m in mats], h + 1, "point")
    h = (K + 1) // 2
    src = list(range(h)) + [K - 1 - k for k in range(h, K)]
    mats = [eye] * h + [H] * (K - h)
    if K % 2:
        mats[h - 1] = Pr
    return _from_lists(src, mats, [c - m @ c for m in mats], h, "point")


def _pieces(sym: Symmetry, M: int, closed: bool) -> int:
    if sym.kind == "rotation":
        if not closed:
            raise InvalidInputError("symmetry: a rotational symmetry needs a closed directrix")
        if (M - 1) % sym.order:
            raise InvalidInputError(f"symmetry: M - 1 = {M - 1} directrix edges are not divisible by the "
                                    f"order {sym.order}")
        return (M - 1) // sym.order
    if closed and (M - 1) % 2:
        raise InvalidInputError(f"symmetry: a mirrored closed directrix needs an even number of edges, "
                                f"received M - 1 = {M - 1}")
    return 0


def normal_expansion(sym: Symmetry | None, M: int, closed: bool) -> Expansion:
    """Expansion of plane normals along the directrix (rows of ``(M, 3)`` or ``(M, N, 3)``)."""
    if sym is None:
        return tied_last_expansion(M, "vector") if closed else identity_expansion(M)
    Mp = _pieces(sym, M, closed)
    eye = np.eye(3)
    zero = np.zeros(3)
    if sym.kind == "rotation":
        src, mats = [], []
        for p in range(sym.order):
            R = sym.rotation_matrix(p)
            src += list(range(Mp))
            mats += [R] * Mp
        src.append(0)
        mats.append(eye)
        return _from_lists(src, mats, [zero] * len(src), Mp, "vector")
    H = sym.mirror_matrix()
    nrm = np.asarray(sym.plane_normal) / np.linalg.norm(sym.plane_normal)
    along = np.outer(nrm, nrm)  # at a fixed point of the reversal the tangent is normal to the mirror
    if closed:
        h = (M - 1) // 2
        src = list(range(h + 1)) + [M - 1 - j for j in range(h + 1, M - 1)] + [0]
        mats = [along] + [eye] * (h - 1) + [along] + [-H] * (h - 1) + [along]
        return _from_lists(src, mats, [zero] * M, h + 1, "vector")
    h = (M + 1) // 2
    src = list(range(h)) + [M - 1 - j for j in range(h, M)]
    mats = [eye] * h + [-H] * (M - h)
    if M % 2:
        mats[h - 1] = along
    return _from_lists(src, mats, [zero] * M, h, "vector")


def apex_expansion(sym: Symmetry | None, M: int, closed: bool) -> Expansion:
    """Expansion of the ``(M,)`` apex values; ``apex[j]`` serves the step ``j - 1 -> j``."""
    if sym is None:
        return Expansion(np.arange(M), np.arange(M), modes=np.zeros(M, int))
    Mp = _pieces(sym, M, closed)
    if sym.kind == "rotation":
        # base row b is the step b -> b + 1 of the first piece; apex[0] is unused and copies apex[M - 1]
        src = [Mp - 1] + [(j - 1) % Mp for j in range(1, M)]
        modes = np.zeros(M, int)
        rep = np.arange(1, Mp + 1)
        return Expansion(np.asarray(src), rep, modes=modes)
    # mirror: step j -> j+1 ... apex[M - j] = 1 / apex[j]
    src = np.zeros(M, int)
    modes = np.zeros(M, int)
    half = M // 2  # steps 1 .. half are free (the middle one is self-paired when M is even)
    reps = list(range(1, half + 1))
    for j in range(1, M):
        if j <= half:
            src[j] = j - 1
        else:
            src[j] = M - j - 1
            modes[j] = APEX_INVERSE
    if M % 2 == 0:
        modes[half] = APEX_ONE
    src[0] = 0
    return Expansion(src, np.asarray(reps), modes=modes)


def symmetry_mismatch(sym: Symmetry, control_points: np.ndarray, closed: bool) -> float:
    """Largest distance between the control points and their symmetrized version, over the bounding-box diagonal."""
    Q = np.asarray(control_points, dtype=float)
    e = control_point_expansion(sym, Q.shape[0], closed)
    Qs = e.apply_numpy(Q[e.rep])
    return float(np.linalg.norm(Qs - Q, axis=1).max() / max(np.linalg.norm(np.ptp(Q, axis=0)), 1e-300))


def resolve(sym: Symmetry | None, control_points, closed: bool) -> tuple[Symmetry | None, float]:
    """The symmetry that maps the initial control points onto themselves best, and how far off it is.

    For a rotation without a given ``step``, every step ``s <= n/2`` coprime to the order is tried
    about both senses of the axis (step ``n - s`` about ``axis`` is step ``s`` about ``-axis``); with a
    given step, both senses of it. The mismatch is
    :func:`symmetry_mismatch`: 0 for a curve that has the symmetry, about 0.7 for a wrong step.

    Parameters
    ----------
    sym : Symmetry or None
    control_points : (K, 3) float array
    closed : bool

    Returns
    -------
    symmetry : Symmetry or None
        ``sym`` with its step (and, for a given step, its sense) chosen.
    mismatch : float
        Largest distance of a control point from its symmetric image, over the bounding-box diagonal.

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 20, endpoint=False)
    >>> r = 1 + 0.3 * np.cos(5 * t)                      # a (2, 5) torus knot
    >>> Q = np.c_[r * np.cos(2 * t), r * np.sin(2 * t), 0.3 * np.sin(5 * t)]
    >>> sym, off = resolve(Symmetry("rotation", 5), Q, closed=True)
    >>> sym.step, off < 1e-12
    (2, True)
    """
    if sym is None:
        return None, 0.0
    if sym.kind != "rotation":
        return sym, symmetry_mismatch(sym, control_points, closed)
    if sym.step is not None:
        candidates = [sym, sym.flipped()]
    else:
        steps = [s for s in range(1, sym.order // 2 + 1) if math.gcd(s, sym.order) == 1]
        candidates = [c for s in steps for c in (sym.with_step(s), sym.flipped().with_step(s))]
    scored = [(symmetry_mismatch(c, control_points, closed), i, c) for i, c in enumerate(candidates)]
    mismatch, _, best = min(scored, key=lambda t: (t[0], t[1]))
    return best, mismatch


def orient(sym: Symmetry | None, control_points, closed: bool) -> Symmetry | None:
    """The symmetry of :func:`resolve`, without its mismatch."""
    return resolve(sym, control_points, closed)[0]


def check_symmetric_start(sym: Symmetry, mismatch: float) -> None:
    """Refuse a start that the symmetry would replace by another curve (see :data:`START_TOLERANCE`).

    Raises
    ------
    ctubes.errors.InvalidInputError
        Naming the symmetry, the best step found and how far off it is.
    """
    if mismatch <= START_TOLERANCE:
        return
    if sym.kind == "rotation":
        what = (f"no {sym.order}-fold rotation about {list(sym.axis)} through {list(sym.center)} maps the "
                f"directrix onto itself: the best (a turn of {360.0 * (sym.step or 1) / sym.order:g} degrees "
                f"per {sym.order}th of the control points) is off by")
    else:
        what = (f"the mirror through {list(sym.center)} with normal {list(sym.plane_normal)} does not map the "
                "directrix onto itself reversed: it is off by")
    raise InvalidInputError(
        f"symmetry: {what} {mismatch:.3g} of the bounding-box diagonal (at most {START_TOLERANCE:g} is "
        "symmetrized); symmetrizing would start from another curve. Check symmetry.order, axis, center "
        "(or plane_normal), or remove [symmetry]")
