"""L-BFGS-B on a :class:`NetworkProblem`: the driver of :func:`ctubes.optimize.optimize`, network results.

Stopping rules ``gtol`` and ``ftol`` from the stage (Table 1: 1e-5 and 1e-10), a progress line
at most twice a second, one history row per iteration, non-finite evaluations backed off, and
Ctrl-C (or a callback returning True) keeps the best state found.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

from ctubes.network.problem import NetworkProblem, NetworkState
from ctubes.network.spec import NetworkSpec, NetworkStage
from ctubes.optimize.driver import minimize_lbfgsb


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
    last_line = [0.0]

    def show(k, f, gnorm, values, terms):
        now = time.perf_counter()
        if progress and now - last_line[0] >= 0.5:
            last_line[0] = now
            parts = " ".join(f"{n}={terms[n]:.2e}" for n in terms)
            stream.write(f"[{stage.name}] it {k:5d}  J {f:.6e}  |g| {gnorm:.2e}  {parts}\n")
            stream.flush()

    def should_stop(k, x, info):
        return callback is not None and callback(k, info)

    run = minimize_lbfgsb(problem.value_and_grad, problem.x0, max_iterations=stage.max_iterations, gtol=stage.gtol,
                          ftol=stage.ftol, describe=problem.name_values, should_stop=should_stop, progress=show,
                          t_start=t_start, backoff_gradient="best", start_name="state",
                          no_iterations_message="no iterations")
    if progress:
        stream.write(f"[{stage.name}] {run.status} after {run.iterations} iterations: J {run.f_best:.6e}\n")
        stream.flush()
    return NetworkResult(
        state=problem.state_from(run.x_best), status=run.status, message=run.message, iterations=run.iterations,
        evaluations=run.evaluations, compile_s=compile_s, time_s=time.perf_counter() - t_start,
        objective=run.f_best, terms=problem.name_values(run.values_best), initial_objective=run.f0,
        initial_terms=problem.name_values(run.values0), history=run.history, eval_ms=run.eval_ms, stage=stage.name,
        num_variables=problem.size)
