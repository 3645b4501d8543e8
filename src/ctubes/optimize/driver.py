"""The one L-BFGS-B driving loop shared by :func:`ctubes.optimize.optimize` and :func:`ctubes.network.optimize_network`.

The driver sees a :class:`DriverProblem` (a start, a value-and-gradient, term names and weights)
and a :class:`SolveOptions` (stopping rules and hooks); the solvers wrap it with their own
problems, progress lines and checkpoints.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.optimize import minimize

from ctubes._threads import single_threaded_blas

__all__ = ["DEFAULT_MAXCOR", "DriverProblem", "DriverResult", "SolveOptions", "abnormal_status", "block_scales",
           "minimize_lbfgsb"]

#: L-BFGS memory (scipy's ``maxcor``): scipy's default, 10 (see :class:`SolveOptions`).
DEFAULT_MAXCOR = 10


class DriverProblem(Protocol):
    """What :func:`minimize_lbfgsb` minimizes.

    Attributes
    ----------
    x0 : (n,) float array
        Start.
    term_names : sequence of str
    weights : (T,) float array
        The objective is ``weights @ term values``.
    """

    x0: np.ndarray
    term_names: Sequence[str]
    weights: np.ndarray

    def value_and_grad(self, x) -> tuple[float, np.ndarray, np.ndarray]:
        """``(f, g (n,), term values (T,))`` at ``x``."""

    def name_values(self, values) -> dict:
        """Term values by name (the ones a history row keeps)."""


@dataclass(frozen=True)
class SolveOptions:
    """Stopping rules and hooks of one :func:`minimize_lbfgsb` call.

    Attributes
    ----------
    max_iterations : int
        Iterations allowed in this call (``maxfun`` is ``max(15000, 20 * max_iterations)``).
    gtol, ftol : float
        L-BFGS-B stopping rules (the stage's).
    on_iteration : callable, optional
        ``on_iteration(k, x, f, values, evaluations)`` after the history row and the progress call
        (checkpoints); ``evaluations`` counts this call's evaluations so far, the initial one included.
    should_stop : callable, optional
        ``should_stop(k, x, info) -> bool | None`` with ``info`` = ``objective, grad_norm, terms``;
        True ends the run as ``"interrupted"``.
    progress : callable, optional
        ``progress(k, f, gnorm, values, terms)`` every iteration (it throttles itself).
    first_iteration : int
        Iterations already done (a resumed run): numbering continues from there.
    history : list, optional
        Rows of earlier iterations; new rows are appended to it.
    t_start : float, optional
        ``time.perf_counter()`` origin of the history's ``time_s`` (default: now).
    backoff_gradient : {"last", "best"}
        Gradient returned with the back-off value at a non-finite evaluation: the last finite one
        or the best state's.
    maxcor : int
        L-BFGS memory: correction pairs kept (scipy's ``maxcor``).
    blocks : sequence of slice, optional
        The variable blocks of ``x`` (a tube's control points, plane normals, apex, ...). With two or more,
        L-BFGS-B runs on scaled variables ``y = x / s`` with one scale per block (:func:`block_scales`);
        None (or one block) leaves ``x`` as it is. ``gtol`` still applies to the gradient over ``x``.
    transforms : sequence of (slice, (m, m) array, k), optional
        Linear changes of variables inside blocks: L-BFGS-B runs on ``z`` with ``x[sl] = (B (x) I_k) z[sl]``
        (``x[sl]`` as ``m`` rows of ``k`` values, ``B`` acting on the rows; then the block scale), so its first
        inverse-Hessian guess over ``x[sl]`` is ``B B^T (x) I_k`` instead of a multiple of the identity
        (:func:`ctubes.optimize.precondition.smoothing_transform`).
    """

    max_iterations: int
    gtol: float = 1e-5
    ftol: float = 1e-10
    on_iteration: Callable | None = None
    should_stop: Callable | None = None
    progress: Callable | None = None
    first_iteration: int = 0
    history: list | None = None
    t_start: float | None = None
    backoff_gradient: str = "last"
    maxcor: int = DEFAULT_MAXCOR
    blocks: Sequence[slice] | None = None
    transforms: Sequence[tuple] | None = None


def block_scales(gradient, blocks: Sequence[slice] | None, limit: float = 1e3) -> np.ndarray:
    """One scale per variable block that equalizes the blocks' initial gradient RMS (a diagonal preconditioner).

    L-BFGS-B is not invariant to scaling the variables: its first step has unit length and its initial
    Hessian is one multiple of the identity for every variable. When blocks differ in how strongly the
    objective depends on them (plane normals next to apex values, control points next to an angle), a step
    sized for one is far too long or too short for the other. Scaling block ``b`` by ``s_b = r / rms(g_b)``,
    with ``r`` the geometric mean of the blocks' gradient RMS, makes the scaled gradient ``s * g`` equally
    large in every block; the scales' geometric mean is 1, so one block alone keeps ``s = 1``.

    Parameters
    ----------
    gradient : (n,) float array
        Gradient at the start.
    blocks : sequence of slice or None
        The blocks; entries of no block keep scale 1.
    limit : float
        Scales are clipped to ``[1 / limit, limit]``; a block with a zero or non-finite gradient keeps 1.

    Returns
    -------
    (n,) float array

    Examples
    --------
    >>> block_scales(np.array([1.0, 1.0, 100.0]), [slice(0, 2), slice(2, 3)])
    array([10. , 10. ,  0.1])
    >>> block_scales(np.array([3.0, 4.0]), [slice(0, 2)])
    array([1., 1.])
    """
    g = np.asarray(gradient, dtype=float)
    scale = np.ones_like(g)
    rms = {}
    for b in blocks or ():
        r = float(np.sqrt(np.mean(g[b] ** 2))) if g[b].size else 0.0
        if np.isfinite(r) and r > 0:
            rms[(b.start, b.stop)] = (b, r)
    if len(rms) < 2:
        return scale
    ref = float(np.exp(np.mean([np.log(r) for _, r in rms.values()])))
    for b, r in rms.values():
        scale[b] = np.clip(ref / r, 1.0 / limit, limit)
    return scale


@dataclass
class DriverResult:
    """Outcome of :func:`minimize_lbfgsb`.

    Attributes
    ----------
    x_best : (n,) float array
        Lowest-objective point evaluated (the start if nothing was lower).
    f_best : float
    g_best : (n,) float array
    values_best : object
        The third output of ``value_and_grad`` at ``x_best`` (the term values).
    status : str
        ``"converged"``, ``"max_iterations"``, ``"stalled"``, ``"interrupted"`` or ``"failed"``.
    message : str
    iterations : int
        Last iteration number (``first_iteration`` plus the iterations of this call).
    evaluations : int
        Value-and-gradient evaluations of this call, the initial one included.
    eval_time_s : float
        Time spent in the evaluations requested by L-BFGS-B (the initial one excluded).
    nonfinite : int
        Evaluations that returned NaN or inf.
    history : list of dict
        ``iteration, objective, grad_norm, terms, time_s`` per iteration.
    f0 : float
    values0 : object
        Objective and term values at ``x0``.
    last_g : (n,) float array
        Last finite gradient L-BFGS-B received (zeros if none).
    solve_s : float
        Wall time of the L-BFGS-B loop (0 when it did not run).
    """

    x_best: np.ndarray
    f_best: float
    g_best: np.ndarray
    values_best: object
    status: str
    message: str
    iterations: int
    evaluations: int
    eval_time_s: float
    nonfinite: int
    history: list = field(default_factory=list)
    f0: float = float("nan")
    values0: object = None
    last_g: np.ndarray | None = None
    solve_s: float = 0.0

    @property
    def eval_ms(self) -> float:
        """Mean wall time of one evaluation requested by L-BFGS-B, in milliseconds."""
        return 1e3 * self.eval_time_s / max(self.evaluations - 1, 1)


def abnormal_status(objective: float, gradient, gtol: float) -> tuple[str, str]:
    """Status of a run whose L-BFGS-B line search ended abnormally (``ABNORMAL_TERMINATION_IN_LNSRCH``).

    The line search stops abnormally when no step along the search direction
    lowers the objective by the sufficient-decrease amount, typically because
    the objective is already as low as round-off lets it go. The best point
    found is then kept, and it counts as

    * ``"converged"`` when its projected gradient is small relative to the
      objective: ``max|g_i| <= gtol * max(1, |objective|)`` (scipy's own test is
      ``max|g_i| <= gtol``, absolute; the relative form accepts the same point at
      a large objective, where round-off in the objective limits the gradient);
      there are no bounds, so the projected gradient is the gradient itself;
    * ``"stalled"`` otherwise: a usable state (finite, no worse than the start)
      that is not a verified minimum;
    * ``"failed"`` when the objective or the gradient is not finite.

    Parameters
    ----------
    objective : float
        Objective at the best point.
    gradient : (n,) float array
        Gradient of the objective over the free variables at that point.
    gtol : float
        The stage's ``gtol``.

    Returns
    -------
    (status, message) : tuple of str

    Examples
    --------
    >>> abnormal_status(1e4, np.array([0.05, -0.02]), 1e-5)[0]
    'converged'
    >>> abnormal_status(1e-2, np.array([0.05, -0.02]), 1e-5)[0]
    'stalled'
    >>> abnormal_status(float("nan"), np.zeros(2), 1e-5)[0]
    'failed'
    """
    g = np.asarray(gradient, dtype=float)
    gmax = float(np.max(np.abs(g))) if g.size else 0.0
    if not (np.isfinite(objective) and np.isfinite(gmax)):
        return "failed", "the line search ended abnormally at a non-finite objective or gradient"
    limit = gtol * max(1.0, abs(float(objective)))
    if gmax <= limit:
        return "converged", (f"converged: the line search could not improve further and the projected gradient "
                             f"max|g| = {gmax:.3g} <= gtol * max(1, |J|) = {limit:.3g}")
    return "stalled", (f"stalled: the line search could not lower the objective further (ABNORMAL_TERMINATION_IN_"
                       f"LNSRCH); max|g| = {gmax:.3g} > gtol * max(1, |J|) = {limit:.3g}, so the best state is kept "
                       f"as a usable but unverified minimum")


def minimize_lbfgsb(problem: DriverProblem, options: SolveOptions, x0=None, *, minimizer: Callable = minimize
                    ) -> DriverResult:
    """Minimize ``problem`` with scipy's L-BFGS-B, keeping the best state and one history row per iteration.

    Parameters
    ----------
    problem : DriverProblem
        ``start_name`` (optional attribute, default ``"parameters"``) names its variables in messages.
    options : SolveOptions
    x0 : (n,) float array, optional
        Start (default ``problem.x0``; a resumed run passes its checkpoint's).
    minimizer : callable
        ``scipy.optimize.minimize`` or a stand-in with its signature (tests make it end abnormally).

    Returns
    -------
    DriverResult

    Examples
    --------
    >>> class Bowl:
    ...     x0, term_names, weights = np.array([1.0, -2.0]), ("d2",), np.ones(1)
    ...     def value_and_grad(self, x):
    ...         return float(x @ x), 2 * x, np.array([x @ x])
    ...     def name_values(self, values):
    ...         return {"d2": float(values[0])}
    >>> r = minimize_lbfgsb(Bowl(), SolveOptions(max_iterations=50, gtol=1e-8, ftol=1e-12))
    >>> r.status, bool(r.f_best < 1e-12)
    ('converged', True)
    """
    run = _Run(problem, options, problem.x0 if x0 is None else x0)
    status, message, solve_s = "failed", "", 0.0
    if not np.isfinite(run.f0):
        message = f"the objective is not finite at the initial {getattr(problem, 'start_name', 'parameters')}"
    elif options.max_iterations <= 0:
        status, message = "max_iterations", "no iterations left"
    else:
        t_solve = time.perf_counter()
        status, message = run.solve(minimizer)
        solve_s = time.perf_counter() - t_solve
    if run.nonfinite:
        message += f"; {run.nonfinite} non-finite evaluation(s) backed off"
    best = run.best
    return DriverResult(x_best=best["x"], f_best=float(best["f"]), g_best=best["g"], values_best=best["v"],
                        status=status, message=message, iterations=run.k, evaluations=run.evals,
                        eval_time_s=run.eval_time, nonfinite=run.nonfinite, history=run.history,
                        f0=float(run.f0), values0=run.v0, last_g=run.last_g, solve_s=solve_s)


class _Run:
    """The state of one L-BFGS-B call: best point, counters, the last few evaluations, the history."""

    def __init__(self, problem: DriverProblem, options: SolveOptions, x0):
        self.problem, self.options = problem, options
        self.t_start = time.perf_counter() if options.t_start is None else options.t_start
        self.history = [] if options.history is None else options.history
        self.x0 = np.asarray(x0, dtype=float)
        self.f0, g0, self.v0 = problem.value_and_grad(self.x0)
        self.best = {"f": self.f0, "x": self.x0.copy(), "v": self.v0, "g": g0}
        # L-BFGS-B sees z with x = scale * (T z): T block-diagonal (options.transforms, identity elsewhere), the
        # scale all ones unless the blocks' gradients (over T z) differ, see block_scales
        self.transforms = [(sl, np.asarray(B, dtype=float), int(k)) for sl, B, k in options.transforms or ()]
        self.scale = np.ones_like(self.x0)
        if np.isfinite(g0).all():
            self.scale = block_scales(self._transpose(g0), options.blocks)
        self.scaled = bool(np.any(self.scale != 1.0)) or bool(self.transforms)
        self.evals, self.eval_time, self.nonfinite = 1, 0.0, 0
        self.k, self.stopped, self.gtol_reached = options.first_iteration, None, False
        self.last_g = np.zeros_like(self.x0)
        self.cache: dict = {}

    def _transpose(self, v):
        """``T^T v``."""
        if not self.transforms:
            return v
        v = np.array(v, dtype=float)
        for sl, B, k in self.transforms:
            v[sl] = (B.T @ v[sl].reshape(-1, k)).ravel()
        return v

    def x_of(self, z):
        """``x = scale * (T z)``."""
        if self.transforms:
            z = np.array(z, dtype=float)
            for sl, B, k in self.transforms:
                z[sl] = (B @ z[sl].reshape(-1, k)).ravel()
        return z * self.scale

    def z_of(self, x):
        """The inverse of :meth:`x_of`."""
        z = np.asarray(x, dtype=float) / self.scale
        for sl, B, k in self.transforms:
            z[sl] = np.linalg.solve(B, z[sl].reshape(-1, k)).ravel()
        return z

    def grad_z(self, g):
        """The gradient over ``z``: ``T^T (scale * g)``."""
        return self._transpose(g * self.scale)

    def fun(self, y):
        x = self.x_of(y)
        t0 = time.perf_counter()
        f, g, values = self.problem.value_and_grad(x)
        self.eval_time += time.perf_counter() - t0
        self.evals += 1
        if not (np.isfinite(f) and np.isfinite(g).all()):
            # back off: a huge value makes the line search shrink the step; keep a sane gradient
            self.nonfinite += 1
            big = abs(self.best["f"]) * 1e6 + 1e10 if np.isfinite(self.best["f"]) else 1e30
            return big, self.grad_z(self.last_g if self.options.backoff_gradient == "last" else self.best["g"])
        self.last_g = g
        # the iteration callback asks for the accepted point, almost always among the last few evaluated
        self.cache[y.tobytes()] = (f, g, values)
        while len(self.cache) > 4:
            del self.cache[next(iter(self.cache))]
        if f < self.best["f"]:
            self.best.update(f=f, x=x.copy(), v=values, g=g)
        return f, self.grad_z(g)

    def callback(self, intermediate_result):
        opts = self.options
        y = np.asarray(intermediate_result.x)
        x = self.x_of(y)
        hit = self.cache.get(y.tobytes())
        f, g, values = hit if hit is not None else self.problem.value_and_grad(x)
        self.k += 1
        k = self.k
        gnorm = float(np.linalg.norm(g))
        terms = self.problem.name_values(values)
        self.history.append({"iteration": k, "objective": float(f), "grad_norm": gnorm, "terms": terms,
                             "time_s": time.perf_counter() - self.t_start})
        if opts.progress is not None:
            opts.progress(k, f, gnorm, values, terms)
        if opts.on_iteration is not None:
            opts.on_iteration(k, x, f, values, self.evals)
        if opts.should_stop is not None and opts.should_stop(k, x, {"objective": float(f), "grad_norm": gnorm,
                                                                    "terms": terms}):
            self.stopped = "stopped by the callback"
            raise StopIteration
        if self.scaled and float(np.max(np.abs(g), initial=0.0)) <= opts.gtol:
            # scipy tests the gradient over z, T^T (s * g); the stage's rule is on g itself
            self.gtol_reached = True
            raise StopIteration

    def _scipy_gtol(self) -> float:
        """scipy's test is on ``max|T^T (s * g)|``: with a transform it is left to the callback (0); with scales
        alone ``gtol * min(s)`` is never looser than the stage's rule, which the callback tests on ``g``."""
        return 0.0 if self.transforms else self.options.gtol * float(self.scale.min())

    def solve(self, minimizer) -> tuple[str, str]:
        opts = self.options
        try:
            with single_threaded_blas():
                res = minimizer(self.fun, self.z_of(self.x0), jac=True, method="L-BFGS-B", callback=self.callback,
                                options={"maxiter": opts.max_iterations,
                                         "maxfun": max(15000, 20 * opts.max_iterations),
                                         "gtol": self._scipy_gtol(), "ftol": opts.ftol,
                                         "maxcor": opts.maxcor})
        except KeyboardInterrupt:
            return "interrupted", "interrupted (Ctrl-C); keeping the best state"
        message = str(res.message)
        if self.stopped:
            return "interrupted", self.stopped
        if self.gtol_reached:
            return "converged", "CONVERGENCE: NORM OF PROJECTED GRADIENT <= PGTOL"
        if res.status == 0:
            return "converged", message
        if res.status == 1:
            return "max_iterations", message
        if "ABNORMAL" in message.upper():
            # the line search found no lower point: judge the best state by its gradient
            return abnormal_status(float(self.best["f"]), self.best["g"], opts.gtol)
        return "failed", message
