"""The one L-BFGS-B driving loop shared by :func:`ctubes.optimize.optimize` and :func:`ctubes.network.optimize_network`.

Private: the solvers wrap it with their own problems, results, progress lines and checkpoints.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from ctubes._threads import single_threaded_blas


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


def minimize_lbfgsb(value_and_grad: Callable, x0, *, max_iterations: int, gtol: float, ftol: float,
                    describe: Callable = lambda values: {}, on_iteration: Callable | None = None,
                    should_stop: Callable | None = None, progress: Callable | None = None,
                    first_iteration: int = 0, history: list | None = None, t_start: float | None = None,
                    backoff_gradient: str = "last", start_name: str = "parameters",
                    no_iterations_message: str = "no iterations left", minimizer: Callable = minimize
                    ) -> DriverResult:
    """Minimize with scipy's L-BFGS-B, keeping the best state and one history row per iteration.

    Parameters
    ----------
    value_and_grad : callable
        ``value_and_grad(x) -> (f, g, values)`` with ``x``, ``g`` of shape (n,).
    x0 : (n,) float array
        Start.
    max_iterations : int
        Iterations allowed in this call (``maxfun`` is ``max(15000, 20 * max_iterations)``).
    gtol, ftol : float
        L-BFGS-B stopping rules (the stage's).
    describe : callable
        ``describe(values) -> dict`` of named term values, stored in the history.
    on_iteration : callable, optional
        ``on_iteration(k, x, f, values, evaluations)`` after the history row and the progress call;
        ``evaluations`` counts this call's evaluations so far, the initial one included.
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
    start_name : str
        What ``x0`` is called in the message when the objective is not finite there.
    no_iterations_message : str
        Message when ``max_iterations`` is 0.
    minimizer : callable
        ``scipy.optimize.minimize`` or a stand-in with its signature (tests make it end abnormally).

    Returns
    -------
    DriverResult

    Examples
    --------
    >>> r = minimize_lbfgsb(lambda x: (float(x @ x), 2 * x, None), np.array([1.0, -2.0]),
    ...                     max_iterations=50, gtol=1e-8, ftol=1e-12)
    >>> r.status, bool(r.f_best < 1e-12)
    ('converged', True)
    """
    t_start = time.perf_counter() if t_start is None else t_start
    history = [] if history is None else history
    x0 = np.asarray(x0, dtype=float)
    f0, g0, v0 = value_and_grad(x0)
    best = {"f": f0, "x": x0.copy(), "v": v0, "g": g0}
    stats = {"evals": 1, "eval_time": 0.0, "nonfinite": 0, "k": first_iteration, "stopped": None,
             "last_g": np.zeros_like(x0)}
    cache: dict = {}

    def fun(x):
        t0 = time.perf_counter()
        f, g, values = value_and_grad(x)
        stats["eval_time"] += time.perf_counter() - t0
        stats["evals"] += 1
        if not (np.isfinite(f) and np.isfinite(g).all()):
            # back off: a huge value makes the line search shrink the step; keep a sane gradient
            stats["nonfinite"] += 1
            big = abs(best["f"]) * 1e6 + 1e10 if np.isfinite(best["f"]) else 1e30
            return big, (stats["last_g"] if backoff_gradient == "last" else best["g"])
        stats["last_g"] = g
        # the iteration callback asks for the accepted point, almost always among the last few evaluated
        cache[x.tobytes()] = (f, g, values)
        while len(cache) > 4:
            del cache[next(iter(cache))]
        if f < best["f"]:
            best.update(f=f, x=x.copy(), v=values, g=g)
        return f, g

    def callback(intermediate_result):
        x = np.asarray(intermediate_result.x)
        hit = cache.get(x.tobytes())
        f, g, values = hit if hit is not None else value_and_grad(x)
        stats["k"] += 1
        k = stats["k"]
        gnorm = float(np.linalg.norm(g))
        terms = describe(values)
        history.append({"iteration": k, "objective": float(f), "grad_norm": gnorm, "terms": terms,
                        "time_s": time.perf_counter() - t_start})
        if progress is not None:
            progress(k, f, gnorm, values, terms)
        if on_iteration is not None:
            on_iteration(k, x, f, values, stats["evals"])
        if should_stop is not None and should_stop(k, x, {"objective": float(f), "grad_norm": gnorm,
                                                          "terms": terms}):
            stats["stopped"] = "stopped by the callback"
            raise StopIteration

    status, message, solve_s = "failed", "", 0.0
    if not np.isfinite(f0):
        message = f"the objective is not finite at the initial {start_name}"
    elif max_iterations <= 0:
        status, message = "max_iterations", no_iterations_message
    else:
        t_solve = time.perf_counter()
        try:
            with single_threaded_blas():
                res = minimizer(fun, x0, jac=True, method="L-BFGS-B", callback=callback,
                               options={"maxiter": max_iterations, "maxfun": max(15000, 20 * max_iterations),
                                        "gtol": gtol, "ftol": ftol, "maxcor": 10})
            message = str(res.message)
            if stats["stopped"]:
                status, message = "interrupted", stats["stopped"]
            elif res.status == 0:
                status = "converged"
            elif res.status == 1:
                status = "max_iterations"
            elif "ABNORMAL" in message.upper():
                # the line search found no lower point: judge the best state by its gradient
                status, message = abnormal_status(float(best["f"]), best["g"], gtol)
            else:
                status = "failed"
        except KeyboardInterrupt:
            status, message = "interrupted", "interrupted (Ctrl-C); keeping the best state"
        solve_s = time.perf_counter() - t_solve
    if stats["nonfinite"]:
        message += f"; {stats['nonfinite']} non-finite evaluation(s) backed off"
    return DriverResult(x_best=best["x"], f_best=float(best["f"]), g_best=best["g"], values_best=best["v"],
                        status=status, message=message, iterations=stats["k"], evaluations=stats["evals"],
                        eval_time_s=stats["eval_time"], nonfinite=stats["nonfinite"], history=history,
                        f0=float(f0), values0=v0, last_g=stats["last_g"], solve_s=solve_s)
