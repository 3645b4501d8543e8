"""L-BFGS-B on a :class:`NetworkProblem`, with the conventions of :func:`ctubes.optimize.optimize`.

Stopping rules ``gtol`` and ``ftol`` from the stage (Table 1: 1e-5 and 1e-10), a progress line
at most twice a second, one history row per iteration, non-finite evaluations backed off, and
Ctrl-C (or a callback returning True) keeps the best state found.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from ..optimize._blas import single_threaded_blas
from ..optimize.solver import abnormal_status
from .design import NetworkSpec, NetworkStage
from .problem import NetworkProblem, NetworkState


@dataclass
class NetworkResult:
    """Outcome of one network stage.

    Attributes
    ----------
    state : NetworkState
        Best state found.
    status : str
        ``converged``, ``max_iterations``, ``interrupted`` or ``failed``.
    message : str
    iterations, evaluations : int
    compile_s, time_s : float
    objective : float
    terms : dict
        Final unweighted values of the active terms.
    initial_objective : float
    initial_terms : dict
    history : list of dict
        ``iteration, objective, grad_norm, terms, time_s`` per iteration.
    eval_ms : float
        Mean wall time of one value-and-gradient evaluation.
    stage : str
    num_variables : int
    """

    state: NetworkState
    status: str
    message: str
    iterations: int
    evaluations: int
    compile_s: float
    time_s: float
    objective: float
    terms: dict
    initial_objective: float
    initial_terms: dict
    history: list = field(default_factory=list)
    eval_ms: float = 0.0
    stage: str = ""
    num_variables: int = 0

    def summary(self) -> dict:
        return {"stage": self.stage, "status": self.status, "message": self.message, "iterations": self.iterations,
                "evaluations": self.evaluations, "compile_s": self.compile_s, "time_s": self.time_s,
                "eval_ms": self.eval_ms, "num_variables": self.num_variables, "objective": self.objective,
                "terms": dict(self.terms), "initial_objective": self.initial_objective,
                "initial_terms": dict(self.initial_terms)}


def optimize_network(spec: NetworkSpec, stage: NetworkStage, state: NetworkState, *, progress: bool = True,
                     callback=None, stream=None) -> NetworkResult:
    """Minimize one stage's objective from ``state``.

    Parameters
    ----------
    spec : NetworkSpec
    stage : NetworkStage
    state : NetworkState
    progress : bool
        Progress line on ``stream`` (stderr) at most twice a second.
    callback : callable, optional
        ``callback(iteration, info) -> bool | None``; True stops (status ``interrupted``).

    Returns
    -------
    NetworkResult
    """
    t_start = time.perf_counter()
    stream = stream or sys.stderr
    problem = NetworkProblem(spec, stage, state)
    compile_s = problem.compile()
    x0 = problem.x0
    f0, g0, v0 = problem.value_and_grad(x0)
    best = {"f": f0, "x": x0.copy(), "v": v0, "g": g0}
    stats = {"evals": 1, "eval_time": 0.0, "k": 0, "last": 0.0, "stopped": None, "nonfinite": 0}
    cache: dict = {}
    history: list = []

    def fun(x):
        t0 = time.perf_counter()
        f, g, v = problem.value_and_grad(x)
        stats["eval_time"] += time.perf_counter() - t0
        stats["evals"] += 1
        if not (np.isfinite(f) and np.isfinite(g).all()):
            stats["nonfinite"] += 1
            return abs(best["f"]) * 1e6 + 1e10, best["g"]
        cache.clear()
        cache[x.tobytes()] = (f, g, v)
        if f < best["f"]:
            best.update(f=f, x=x.copy(), v=v, g=g)
        return f, g

    def on_iteration(intermediate_result):
        x = np.asarray(intermediate_result.x)
        hit = cache.get(x.tobytes())
        f, g, v = hit if hit is not None else problem.value_and_grad(x)
        stats["k"] += 1
        k = stats["k"]
        gnorm = float(np.linalg.norm(g))
        terms = problem.name_values(v)
        history.append({"iteration": k, "objective": float(f), "grad_norm": gnorm, "terms": terms,
                        "time_s": time.perf_counter() - t_start})
        now = time.perf_counter()
        if progress and now - stats["last"] >= 0.5:
            stats["last"] = now
            parts = " ".join(f"{n}={terms[n]:.2e}" for n in terms)
            stream.write(f"[{stage.name}] it {k:5d}  J {f:.6e}  |g| {gnorm:.2e}  {parts}\n")
            stream.flush()
        if callback is not None and callback(k, {"objective": float(f), "grad_norm": gnorm, "terms": terms}):
            stats["stopped"] = "stopped by the callback"
            raise StopIteration

    status, message = "failed", ""
    if not np.isfinite(f0):
        message = "the objective is not finite at the initial state"
    elif stage.max_iterations == 0:
        status, message = "max_iterations", "no iterations"
    else:
        try:
            with single_threaded_blas():
                res = minimize(fun, x0, jac=True, method="L-BFGS-B", callback=on_iteration,
                               options={"maxiter": stage.max_iterations,
                                        "maxfun": max(15000, 20 * stage.max_iterations),
                                        "gtol": stage.gtol, "ftol": stage.ftol, "maxcor": 10})
            message = str(res.message)
            if stats["stopped"]:
                status, message = "interrupted", stats["stopped"]
            elif res.status in (0, 1):
                status = "converged" if res.status == 0 else "max_iterations"
            elif "ABNORMAL" in message.upper():
                # the line search found no lower point: judge the best state by its gradient
                status, message = abnormal_status(float(best["f"]), best["g"], stage.gtol)
            else:
                status = "failed"
        except KeyboardInterrupt:
            status, message = "interrupted", "interrupted (Ctrl-C); keeping the best state"
    if stats["nonfinite"]:
        message += f"; {stats['nonfinite']} non-finite evaluation(s) backed off"
    if progress:
        stream.write(f"[{stage.name}] {status} after {stats['k']} iterations: J {best['f']:.6e}\n")
        stream.flush()
    return NetworkResult(
        state=problem.state_from(best["x"]), status=status, message=message, iterations=stats["k"],
        evaluations=stats["evals"], compile_s=compile_s, time_s=time.perf_counter() - t_start,
        objective=float(best["f"]), terms=problem.name_values(best["v"]), initial_objective=float(f0),
        initial_terms=problem.name_values(v0), history=history,
        eval_ms=1e3 * stats["eval_time"] / max(stats["evals"] - 1, 1), stage=stage.name,
        num_variables=problem.size)
