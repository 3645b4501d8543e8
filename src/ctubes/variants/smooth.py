"""Smooth C-tubes: gluing curves of a smooth directrix by ODE integration (section 3.3.2, Appendix B).

Each gluing curve is written ``G_i(t) = X(t) + l_i(t) R_i(t)`` with a unit ruling
``R_i`` in its construction plane ``Pi_i(t)``. Appendix B states the two conditions in
the Frenet frame of ``X`` (eqs. (17), (18) and (21)), which is undefined where the
curvature vanishes. This module integrates the same two conditions frame-free, in
world coordinates, so straight pieces and inflections are no problem:

* the ruling: ``|R| = 1``, ``R . P = 0`` and the developability of the support patch,
  ``det(T, R, R') = 0`` (eq. (17)), are three linear conditions on ``R'`` whose
  determinant is ``-(P . T)``, non-zero by the admissibility of the planes. Solving
  them gives ``R' = (R . P') (det(P, T, R) / (P . T) (P x R) - P)``;
* the length: ``G'`` must point at the cone apex ``C = X + T / (1 - a)`` (the centre of
  the scale mapping ``sigma_t`` of section 3.3.2). The normal component of
  ``G' x (sigma_t(G) - G)`` vanishing (eq. (21)) gives, for any parametrization with
  speed ``v = |X'|``::

      l' = -v (1 - a) l + l (T . R') ((T . R) - (1 - a) l) / |T x R|^2

  which is eq. (21) with ``T_perp . R = |T x R|`` and ``T_perp . R' = -(T . R)(T . R') / |T x R|``.

Only ``X'``, ``P`` and ``P'`` enter: no curvature, no torsion. The construction fails
only where the paper's does: a plane containing the tangent (``P . T = 0``) or a ruling
along the tangent (``T x R = 0``); both stop the solver with a clear error.

:func:`frenet_frame` and :func:`ruling_angle_rate` (eq. (18)) are kept for checks against
the paper's own formulation.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from ctubes import _jax  # noqa: F401  (float64)
from ctubes._validate import as_float_array
from ctubes.core.construction import construct
from ctubes.core.tube import Tube
from ctubes.errors import DegenerateConstructionError, InvalidInputError
from ctubes.tolerances import DEGENERATE_RTOL, OFF_PLANE_RTOL, TINY
from ctubes.variants.frenet import frenet_frame, frenet_plane_normals, ruling_angle_rate

__all__ = [
    "developability_residual", "discrete_inputs", "discrete_tube", "frenet_frame", "frenet_plane_normals",
    "PLANE_TANGENT_TOL", "ruling_angle_rate", "RULING_TANGENT_TOL", "smooth_ctube", "SmoothCTube",
    "solve_smooth_ctube", "spline_curve",
]

#: |P . T| below which a construction plane counts as containing the directrix tangent.
PLANE_TANGENT_TOL = 1e-6
#: |T x R| below which a ruling counts as tangent to the directrix.
RULING_TANGENT_TOL = 1e-6


@dataclass(frozen=True)
class SmoothCTube:
    """Solution of the smooth C-tube equations.

    Attributes
    ----------
    t : (T,) float array
        Output parameters.
    directrix : (T, 3) float array
        ``X(t)``.
    vertices : (T, N, 3) float array
        ``vertices[k, i] = G_i(t[k])``, the semi-discrete tube sampled at ``t``.
    rulings : (T, N, 3) float array
        Unit ruling directions ``R_i(t)``.
    lengths : (T, N) float array
        ``l_i(t)``, so that ``vertices = directrix + lengths * rulings``.
    nfev : int
        Right-hand-side evaluations of the solver.
    """

    t: np.ndarray
    directrix: np.ndarray
    vertices: np.ndarray
    rulings: np.ndarray
    lengths: np.ndarray
    nfev: int
    dense: Callable = field(repr=False, compare=False)

    def state(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Rulings ``(len(t), N, 3)`` and lengths ``(len(t), N)`` at any ``t`` in the solved span (dense output)."""
        y = np.atleast_2d(np.asarray(self.dense(np.atleast_1d(np.asarray(t, dtype=float)))).T)
        N = self.vertices.shape[1]
        R = y[:, : 3 * N].reshape(-1, N, 3)
        R = R / np.linalg.norm(R, axis=-1, keepdims=True)
        return R, y[:, 3 * N:]


class _Degenerate(Exception):
    def __init__(self, reason: str, t: float, i: int):
        super().__init__(reason)
        self.reason, self.t, self.i = reason, float(t), i


def _curve_with_derivatives(directrix):
    """``f(t) -> (X, X', X'')`` for a jax-traceable curve or a tuple of numpy callables."""
    if callable(directrix):
        def x1(t):
            return jax.jvp(directrix, (t,), (jnp.ones_like(t),))

        def x2(t):
            (x, dx), (_, ddx) = jax.jvp(x1, (t,), (jnp.ones_like(t),))
            return x, dx, ddx

        jitted = jax.jit(x2)
        return (lambda t: tuple(np.asarray(v, dtype=float) for v in jitted(jnp.asarray(t, dtype=float)))), True
    if isinstance(directrix, tuple | list) and len(directrix) in (2, 3) and all(map(callable, directrix)):
        fns = list(directrix)

        def numeric(t):
            x, dx = np.asarray(fns[0](t), float), np.asarray(fns[1](t), float)
            ddx = np.asarray(fns[2](t), float) if len(fns) == 3 else np.full(3, np.nan)
            return x, dx, ddx

        return numeric, False
    raise InvalidInputError("directrix: expected a jax-traceable function of t, or a tuple (X, dX[, d2X]) of "
                            f"callables, received {type(directrix).__name__}")


@functools.lru_cache(maxsize=16)
def _jitted_curve_samples(directrix):
    def x1(s):
        return jax.jvp(directrix, (s,), (jnp.ones_like(s),))

    return jax.jit(jax.vmap(x1))


def _curve_samples(directrix, t) -> tuple[np.ndarray, np.ndarray]:
    """``X (T, 3)`` and ``X' (T, 3)`` at the parameters ``t (T,)``: one jitted call for a jax-traceable curve."""
    if callable(directrix):
        X, dX = _jitted_curve_samples(directrix)(jnp.asarray(t, dtype=float))
        return np.asarray(X, dtype=float), np.asarray(dX, dtype=float)
    curve, _ = _curve_with_derivatives(directrix)
    samples = [curve(s) for s in t]
    return np.stack([x for x, _, _ in samples]), np.stack([dx for _, dx, _ in samples])


def _normalize(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rates(dx, P, dP, a, R, l):
    """Frame-free right-hand side: ``(R', l')`` for rulings ``R (N, 3)``, lengths ``l (N,)``."""
    v = np.linalg.norm(dx)
    T = dx / v
    nP = np.linalg.norm(P, axis=-1, keepdims=True)
    Pn = P / nP
    dPn = (dP - Pn * np.sum(Pn * dP, axis=-1, keepdims=True)) / nP
    # Keep the integrated ruling on the unit circle of its plane; the exact flow does so anyway.
    R = R - Pn * np.sum(R * Pn, axis=-1, keepdims=True)
    R = R / np.linalg.norm(R, axis=-1, keepdims=True)
    PT = Pn @ T
    beta = -np.sum(R * dPn, axis=-1)
    det = np.sum(np.cross(Pn, T[None, :]) * R, axis=-1)
    dR = (-beta * det / PT)[:, None] * np.cross(Pn, R) + beta[:, None] * Pn
    TR = R @ T
    s2 = 1.0 - TR**2
    b = 1.0 - a
    dl = -v * b * l + l * (dR @ T) * (TR - b * l) / s2
    return dR, dl, PT, s2


def _plane_function(plane_normals, curve, N: int):
    """``f(t) -> (P (N, 3), P' (N, 3))``."""
    if plane_normals is None:
        def normal_planes(t):
            _, dx, ddx = curve(t)
            dx, ddx = np.asarray(dx), np.asarray(ddx)
            if not np.isfinite(ddx).all():
                raise InvalidInputError("directrix: the default normal planes need X''; pass (X, dX, d2X) "
                                        "or a jax-traceable curve")
            return np.broadcast_to(dx, (N, 3)), np.broadcast_to(ddx, (N, 3))

        return normal_planes
    if callable(plane_normals):
        def pn(t):
            return jax.jvp(lambda s: jnp.broadcast_to(plane_normals(s), (N, 3)), (t,), (jnp.ones_like(t),))

        pn = jax.jit(pn)
        return lambda t: tuple(np.asarray(v) for v in pn(jnp.asarray(t, dtype=float)))
    if isinstance(plane_normals, tuple | list) and len(plane_normals) == 2 and all(map(callable, plane_normals)):
        f, df = plane_normals
        return lambda t: (np.broadcast_to(np.asarray(f(t), float), (N, 3)),
                          np.broadcast_to(np.asarray(df(t), float), (N, 3)))
    raise InvalidInputError("plane_normals: expected None (normal planes), a jax-traceable function of t "
                            "returning (3,) or (N, 3), or a tuple (P, dP) of callables")


def _apex_function(apex):
    if apex is None:
        return lambda t: 1.0
    if callable(apex):
        return lambda t: float(np.asarray(apex(t)))
    value = float(apex)
    return lambda t: value


def _initial_state(G0, x0, P0) -> np.ndarray:
    """The ODE's start ``(unit rulings (3N,), ruling lengths (N,))``, checking the generatrix against its planes."""
    D = G0 - x0
    l0 = np.linalg.norm(D, axis=1)
    scale = max(float(l0.max()), TINY)
    bad = np.flatnonzero(l0 <= DEGENERATE_RTOL * scale)
    if bad.size:
        raise DegenerateConstructionError("generatrix vertex lies on the directrix (zero ruling length)",
                                          j=0, i=int(bad[0]))
    Pn0 = _normalize(P0)
    off = np.abs(np.sum(D * Pn0, axis=1)) / l0
    bad = np.flatnonzero(off > OFF_PLANE_RTOL)
    if bad.size:
        raise DegenerateConstructionError(f"generatrix vertex is off its first construction plane "
                                          f"(|cos| = {off[bad[0]]:.2e})", j=0, i=int(bad[0]))
    return np.concatenate([(D / l0[:, None]).ravel(), l0])


def _traceable(f) -> bool:
    """Whether ``f(t)`` can be traced by JAX (an apex function may also be plain numpy)."""
    try:
        jax.eval_shape(f, jnp.zeros(()))
    except Exception:  # any failure to trace means: call it in Python
        return False
    return True


@functools.lru_cache(maxsize=16)
def _jitted_inputs(directrix, plane_normals, apex, N: int):
    """One jitted ``s -> (X', P (N, 3), P' (N, 3), a)``, kept per (curve, planes, apex) so that repeated solves
    of the same functions compile once."""
    def one(s):
        ds = jnp.ones_like(s)
        (_, dx), (_, ddx) = jax.jvp(lambda r: jax.jvp(directrix, (r,), (jnp.ones_like(r),)), (s,), (ds,))
        a = jnp.asarray(apex(s), dtype=float).reshape(()) if callable(apex) else jnp.zeros(())
        if plane_normals is None:
            return dx, jnp.broadcast_to(dx, (N, 3)), jnp.broadcast_to(ddx, (N, 3)), a
        P, dP = jax.jvp(lambda r: jnp.broadcast_to(plane_normals(r), (N, 3)), (s,), (ds,))
        return dx, P, dP, a

    return jax.jit(one)


def _fused_inputs(directrix, plane_normals, apex, N: int, evaluate, planes, apex_at):
    """``f(s) -> (X', P (N, 3), P' (N, 3), a)`` for the right-hand side, in one jitted call where the curve, the
    planes and the apex are jax-traceable (the solver evaluates it thousands of times: each dispatch counts,
    and an eager apex function would be several)."""
    if callable(directrix) and (plane_normals is None or callable(plane_normals)):
        traced_apex = callable(apex) and _traceable(apex)
        jitted = _jitted_inputs(directrix, plane_normals, apex if traced_apex else None, N)

        def fused(s):
            dx, P, dP, a = (np.asarray(v, dtype=float) for v in jitted(jnp.asarray(s, dtype=float)))
            return dx, P, dP, (float(a) if traced_apex else apex_at(s))

        return fused

    def separate(s):
        return (evaluate(s)[1], *planes(s), apex_at(s))

    return separate


def _rates_function(inputs, N: int):
    """The ODE's right-hand side ``rhs(s, y)``; raises :class:`_Degenerate` where the construction breaks down."""

    def rhs(s, y):
        dx, P, dP, a = inputs(s)
        dR, dl, PT, s2 = _rates(dx, P, dP, a, y[: 3 * N].reshape(N, 3), y[3 * N:])
        if np.abs(PT).min() < PLANE_TANGENT_TOL:
            raise _Degenerate("construction plane contains the directrix tangent (P . T = 0)", s,
                              int(np.argmin(np.abs(PT))))
        if s2.min() < RULING_TANGENT_TOL**2:
            raise _Degenerate("ruling tangent to the directrix (T x R = 0)", s, int(np.argmin(s2)))
        return np.concatenate([dR.ravel(), dl])

    return rhs


def _solution(sol, t, N: int, directrix) -> SmoothCTube:
    """The :class:`SmoothCTube` of a finished ``solve_ivp`` run at the output parameters ``t``."""
    y = sol.y.T
    R = _normalize(y[:, : 3 * N].reshape(-1, N, 3))
    lengths = y[:, 3 * N:]
    X = _curve_samples(directrix, t)[0]
    vertices = X[:, None, :] + lengths[..., None] * R
    return SmoothCTube(t=t, directrix=X, vertices=vertices, rulings=R, lengths=lengths, nfev=int(sol.nfev),
                       dense=sol.sol)


def solve_smooth_ctube(directrix, generatrix, t_eval, plane_normals=None, apex=None, *, rtol: float = 1e-9,
                       atol: float = 1e-11, method: str = "DOP853", max_step: float = np.inf) -> SmoothCTube:
    """Integrate the gluing curves of a smooth C-tube (Appendix B, frame-free).

    Parameters
    ----------
    directrix : callable or tuple of callables
        Either a ``jax.numpy`` function ``X(t) -> (3,)`` (derivatives by ``jax.jvp``;
        e.g. the first item of :func:`ctubes.core.curves.curve_function`, or
        :func:`spline_curve`), or a tuple ``(X, dX)`` / ``(X, dX, d2X)`` of numpy
        callables. Any regular parametrization; it need not be by arc length.
    generatrix : (N, 3) float array
        ``G_i(t_eval[0])``; vertex ``i`` must lie in plane ``Pi_i(t_eval[0])`` and off the directrix.
    t_eval : (T,) float array
        Increasing output parameters; integration runs from ``t_eval[0]`` to ``t_eval[-1]``.
    plane_normals : callable or tuple, optional
        ``P(t) -> (3,)`` or ``(N, 3)`` (jax-traceable) or a tuple ``(P, dP)`` of numpy
        callables; need not be unit. Defaults to the normal planes ``P = X'``
        (a smooth M-tube), which needs ``X''``. See :func:`frenet_plane_normals` for the
        paper's angles ``phi_i``, ``psi_i``.
    apex : callable or float, optional
        Apex-locating function ``a(t)``: the cone apex is ``X + T / (1 - a)``. Defaults to 1.
    rtol, atol : float
        Solver tolerances (scipy ``solve_ivp``).
    method : str
        ``solve_ivp`` method; an explicit high-order one by default.
    max_step : float
        Largest solver step in ``t``.

    Returns
    -------
    SmoothCTube

    Raises
    ------
    InvalidInputError
        Bad shapes or parameters.
    DegenerateConstructionError
        A construction plane contains the directrix tangent or a ruling becomes
        tangent to the directrix (the parameter value is in the message); a vertex on the directrix.

    Examples
    --------
    A smooth M-tube about a circle: the gluing curves are circles too.

    >>> import jax.numpy as jnp
    >>> circle = lambda t: jnp.stack([jnp.cos(t), jnp.sin(t), 0.0 * t])
    >>> G0 = [[1.2, 0, 0], [1, 0, 0.2], [0.8, 0, 0]]
    >>> sol = solve_smooth_ctube(circle, G0, np.linspace(0, np.pi, 5))
    >>> np.round(np.linalg.norm(sol.vertices[:, :, :2], axis=-1), 9).tolist()[-1]
    [1.2, 1.0, 0.8]
    """
    t = as_float_array("t_eval", t_eval, ("T",), min_sizes={0: 2})
    if not (np.diff(t) > 0).all():
        raise InvalidInputError("t_eval: expected strictly increasing parameters")
    G0 = as_float_array("generatrix", generatrix, ("N", 3), min_sizes={0: 1})
    N = len(G0)
    if not (rtol > 0 and atol > 0):
        raise InvalidInputError(f"rtol, atol: expected positive tolerances, received {rtol}, {atol}")
    curve, _ = _curve_with_derivatives(directrix)
    planes = _plane_function(plane_normals, curve, N)
    apex_at = _apex_function(apex)

    def evaluate(s):
        x, dx, _ = curve(s)
        return x, dx

    y0 = _initial_state(G0, evaluate(t[0])[0], planes(t[0])[0])

    rhs = _rates_function(_fused_inputs(directrix, plane_normals, apex, N, evaluate, planes, apex_at), N)
    try:
        sol = solve_ivp(rhs, (t[0], t[-1]), y0, method=method, t_eval=t, rtol=rtol, atol=atol, dense_output=True,
                        max_step=max_step)
    except _Degenerate as exc:
        raise DegenerateConstructionError(f"{exc.reason} at t = {exc.t:.6g}", i=exc.i) from None
    if sol.status != 0:
        raise DegenerateConstructionError(f"ODE solver failed: {sol.message}")
    return _solution(sol, t, N, directrix)


def smooth_ctube(directrix, generatrix, t_eval, plane_normals=None, apex=None, *, rtol: float = 1e-9,
                 atol: float = 1e-11) -> np.ndarray:
    """Gluing curves of a smooth C-tube sampled at ``t_eval``: ``(len(t_eval), N, 3)``.

    Same arguments as :func:`solve_smooth_ctube`, which also returns rulings,
    lengths and dense output.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> line = lambda t: jnp.stack([0.0 * t, 0.0 * t, t])
    >>> V = smooth_ctube(line, [[1.0, 0, 0], [0, 1, 0], [-1, 0, 0]], [0.0, 1.0])
    >>> np.round(V[-1], 9).tolist()  # a prism: straight directrix, no curvature needed
    [[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [-1.0, 0.0, 1.0]]
    """
    return solve_smooth_ctube(directrix, generatrix, t_eval, plane_normals, apex, rtol=rtol, atol=atol).vertices


def spline_curve(control_points, closed: bool):
    """Interpolating cubic spline through ``control_points`` as ``(X, dX, d2X)`` callables of ``t`` in [0, 1].

    The same parametrization as :mod:`ctubes.core.spline` (periodic: ``Q_k`` at ``k / K``;
    natural: ``Q_k`` at ``k / (K - 1)``), so ``spline_curve(Q, c)[0](t_j)`` equals
    ``sample_spline(Q, M, c)[j]`` at ``t_j = j / (M - 1)``.

    Parameters
    ----------
    control_points : (K, 3) float array
    closed : bool

    Returns
    -------
    tuple of three callables ``t -> (3,)``
    """
    Q = as_float_array("control_points", control_points, ("K", 3), min_sizes={0: 3 if closed else 2})
    K = len(Q)
    if closed:
        spline = CubicSpline(np.arange(K + 1) / K, np.vstack([Q, Q[:1]]), bc_type="periodic")
    else:
        spline = CubicSpline(np.linspace(0, 1, K), Q, bc_type="natural")
    d1, d2 = spline.derivative(1), spline.derivative(2)
    return (lambda t: spline(t)), (lambda t: d1(t)), (lambda t: d2(t))


def developability_residual(solution: SmoothCTube, directrix, t, h: float | None = None) -> np.ndarray:
    """``det(T, R_i, R_i')`` of eq. (17) along a solution, ``R'`` by differences of the dense output.

    The derivative is a fourth-order central difference of step ``h`` (in ``t``), so the
    residual does not depend on the right-hand side the solver integrated. By default
    ``h = 1e-3 / max(1, |R'|)``, small against the rulings' rate of turning.

    Returns
    -------
    (len(t), N) float array, in units of ``1 / t`` like ``R'``.
    """
    t = np.asarray(t, dtype=float)
    T = _normalize(_curve_samples(directrix, t)[1])
    R = solution.state(t)[0]
    if h is None:
        probe = 1e-4
        rate = np.linalg.norm(solution.state(t + probe)[0] - R, axis=-1).max() / probe
        h = 1e-3 / max(1.0, float(rate))
    dR = sum(w * solution.state(t + k * h)[0] for k, w in ((-2, 1), (-1, -8), (1, 8), (2, -1))) / (12 * h)
    return np.einsum("tk,tik->ti", T, np.cross(R, dR))


def discrete_inputs(directrix, t, plane_normals=None, apex=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete C-tube inputs that match a smooth one, for :func:`ctubes.construct`.

    Samples ``X_j = X(t_j)`` and ``P_j = P(t_j)``, and converts the apex function so the
    discrete cone apex of step ``j - 1 -> j`` (on the line of edge ``j``, section 3.3.3)
    sits where the smooth one, ``X + T / (1 - a)``, does at the edge's midpoint: with
    ``h = |X_j - X_{j-1}|`` and ``b = 1 - a(t_{j-1/2})``, ``1 - a_j = h b / (1 + h b / 2)``.
    The discrete gluing curves then converge to the smooth ones at second order in ``h``
    (first order if ``a_j = 1 - h b(t_j)`` is used instead).

    Parameters
    ----------
    directrix, plane_normals, apex
        As for :func:`solve_smooth_ctube` (jax-traceable functions, or tuples of callables).
    t : (M,) float array
        Increasing parameters.

    Returns
    -------
    X : (M, 3) float array
    P : (M, N, 3) or (M, 3) float array
        ``(M, 3)`` for the default normal planes.
    a : (M,) float array
    """
    t = as_float_array("t", t, ("M",), min_sizes={0: 2})
    X, dX = _curve_samples(directrix, t)
    if plane_normals is None:
        P = _normalize(dX)
    else:
        P = _plane_samples(plane_normals, t)
    apex_at = _apex_function(apex)
    h = np.linalg.norm(np.diff(X, axis=0), axis=1)
    b = 1.0 - np.array([apex_at(s) for s in 0.5 * (t[1:] + t[:-1])])
    a = np.r_[1.0, 1.0 - h * b / (1.0 + 0.5 * h * b)]
    return X, P, a


def _plane_samples(plane_normals, t) -> np.ndarray:
    """``(M, N, 3)`` plane normals at the parameters ``t``: one jitted call for a jax-traceable function
    (evaluated eagerly, a Frenet-frame normal costs dozens of small dispatches per sample)."""
    if callable(plane_normals):
        t0 = jnp.asarray(t[0], dtype=float)
        N = int(np.prod(jax.eval_shape(plane_normals, t0).shape[:-1], dtype=int)) or 1
        P = jax.jit(jax.vmap(lambda s: jnp.broadcast_to(plane_normals(s), (N, 3))))(jnp.asarray(t, dtype=float))
        return np.asarray(P, dtype=float)
    N = np.atleast_2d(np.asarray(plane_normals[0](t[0]), dtype=float)).shape[0]
    return np.stack([np.broadcast_to(np.asarray(plane_normals[0](s), dtype=float), (N, 3)) for s in t])


def discrete_tube(directrix, generatrix, M: int, plane_normals=None, apex=None, *, t_span=(0.0, 1.0),
                  rtol: float = 1e-10, atol: float = 1e-12):
    """The discrete C-tube that approximates a smooth one, and its distance from the smooth gluing curves.

    Algorithm 1 on :func:`discrete_inputs` at ``M`` equispaced parameters: every quad is
    exactly planar (so it can be fabricated), and the gluing curves are within
    ``O(h^2)`` of the smooth ones of :func:`solve_smooth_ctube`.

    Parameters
    ----------
    directrix, generatrix, plane_normals, apex
        As for :func:`solve_smooth_ctube`.
    M : int
        Directrix vertices, at least 2.
    t_span : (float, float)
        Parameter interval.
    rtol, atol : float
        Tolerances of the smooth reference solution.

    Returns
    -------
    tube : ctubes.Tube
        ``tube.meta["smooth_deviation"]`` is the largest vertex distance from the smooth
        gluing curves, ``tube.meta["smooth_nfev"]`` the solver's evaluations.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> circle = lambda t: jnp.stack([jnp.cos(t), jnp.sin(t), 0.0 * t])
    >>> tube = discrete_tube(circle, [[1.2, 0, 0], [1, 0, 0.2], [0.8, 0, 0]], 40, t_span=(0, 3))
    >>> tube.metrics()["max_quad_nonplanarity"] < 1e-10, tube.meta["smooth_deviation"] < 1e-3
    (True, True)
    """
    if not (isinstance(M, int | np.integer) and M >= 2):
        raise InvalidInputError(f"M: expected an integer >= 2, received {M!r}")
    t = np.linspace(float(t_span[0]), float(t_span[1]), int(M))
    G0 = as_float_array("generatrix", generatrix, ("N", 3), min_sizes={0: 2})
    sol = solve_smooth_ctube(directrix, G0, t, plane_normals, apex, rtol=rtol, atol=atol)
    X, P, a = discrete_inputs(directrix, t, plane_normals, apex)
    V = construct(X, G0, P, a)
    meta = {"smooth_deviation": float(np.abs(V - sol.vertices).max()), "smooth_nfev": sol.nfev}
    return Tube(directrix=X, vertices=V, plane_normals=P, apex=a, closed_generatrix=len(G0) >= 3, meta=meta)
