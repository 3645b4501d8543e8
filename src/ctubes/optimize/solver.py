"""Algorithm 2: scipy L-BFGS-B on the compiled value-and-gradient, with history, progress and checkpoints."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from ..errors import InvalidInputError
from ..io.atomic import atomic_write_text
from ._blas import single_threaded_blas
from .objective import Problem
from .params import TubeParams
from .stage import Stage

CHECKPOINT_VERSION = 1


@dataclass
class OptimizeResult:
    """Outcome of :func:`optimize`.

    Attributes
    ----------
    params : TubeParams
        Final (best) parameters.
    status : str
        ``"converged"``, ``"max_iterations"``, ``"stalled"`` (the line search could not lower the objective
        any further at a usable point, see :func:`abnormal_status`), ``"interrupted"`` (Ctrl-C or the
        callback) or ``"failed"``.
    message : str
    iterations, evaluations : int
    compile_s : float
        Compilation time (small with a warm persistent cache).
    time_s : float
        Wall time of the whole call, compilation included.
    objective : float
    terms : dict
        Final unweighted term values by name.
    history : list of dict
        One per iteration: ``iteration, objective, grad_norm, terms, time_s``.
    eval_ms : float
        Mean wall time of one value-and-gradient evaluation in the solve.
    solve_s : float
        Wall time of the L-BFGS-B loop alone (``time_s`` less problem set-up and compilation).
    nonfinite_evaluations : int
        Evaluations that returned NaN or inf (the line search backed off from them).
    stage : str
    initial_objective : float
    initial_terms : dict
        Term values at the starting point (``history`` starts after the first iteration).
    """

    params: TubeParams
    status: str
    message: str
    iterations: int
    evaluations: int
    compile_s: float
    time_s: float
    objective: float
    terms: dict
    history: list = field(default_factory=list)
    eval_ms: float = 0.0
    nonfinite_evaluations: int = 0
    stage: str = ""
    solve_s: float = 0.0
    initial_objective: float = float("nan")
    initial_terms: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """JSON-able summary without the history."""
        return {"stage": self.stage, "status": self.status, "message": self.message, "iterations": self.iterations,
                "evaluations": self.evaluations, "compile_s": self.compile_s, "time_s": self.time_s,
                "objective": self.objective, "terms": dict(self.terms), "eval_ms": self.eval_ms,
                "nonfinite_evaluations": self.nonfinite_evaluations, "solve_s": self.solve_s,
                "initial_objective": self.initial_objective,
                "initial_terms": dict(self.initial_terms)}

    def to_dict(self) -> dict:
        return {**self.summary(), "params": self.params.to_dict(), "history": list(self.history)}

    @classmethod
    def from_dict(cls, data: dict) -> OptimizeResult:
        data = dict(data)
        data["params"] = TubeParams.from_dict(data["params"])
        return cls(**data)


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


class _Progress:
    def __init__(self, enabled: bool, stage: str, names: list[str], weights: np.ndarray, stream=None):
        self.enabled = enabled
        self.stage = stage
        self.names = names
        self.weights = weights
        self.stream = stream or sys.stderr
        self.last = 0.0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def line(self, k: int, f: float, gnorm: float, values: np.ndarray) -> str:
        weighted = self.weights * values
        top = np.argsort(-weighted)[:3]
        parts = " ".join(f"{self.names[i]}={values[i]:.2e}" for i in top if weighted[i] > 0)
        return f"[{self.stage}] it {k:5d}  J {f:.6e}  |g| {gnorm:.2e}  {parts}"

    def update(self, k, f, gnorm, values, force=False):
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self.last < 0.5:
            return
        self.last = now
        text = self.line(k, f, gnorm, values)
        if self.tty:
            self.stream.write("\r" + text[:160].ljust(160) + ("\n" if force else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()


class _Stop(Exception):
    pass


def _checkpoint(path: Path, problem: Problem, initial: TubeParams, x, iteration, evaluations, objective, history,
                done=None):
    data = {"version": CHECKPOINT_VERSION, "stage": problem.stage.to_dict(), "initial_params": initial.to_dict(),
            "x": np.asarray(x, dtype=float).tolist(), "iteration": int(iteration), "evaluations": int(evaluations),
            "objective": float(objective), "history": history, "params": problem.params_from(x).to_dict()}
    if done is not None:
        data["result"] = done
    atomic_write_text(path, json.dumps(data))


def load_checkpoint(path) -> dict:
    """Read a checkpoint written by :func:`optimize`."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InvalidInputError(f"checkpoint {str(path)!r}: could not be read ({exc})") from None
    if not isinstance(data, dict) or data.get("version") != CHECKPOINT_VERSION:
        raise InvalidInputError(f"checkpoint {str(path)!r}: not a ctubes checkpoint of version {CHECKPOINT_VERSION}")
    return data


def optimize(params: TubeParams, stage: Stage, *, callback: Callable | None = None, progress: bool = True,
             checkpoint_path=None, resume: bool = False, checkpoint_every: float = 5.0) -> OptimizeResult:
    """Minimize the stage's objective over its free variables (Algorithm 2).

    Parameters
    ----------
    params : TubeParams
        Initial parameters.
    stage : Stage
    callback : callable, optional
        ``callback(iteration, params, info) -> bool | None``, called after every iteration with the
        current :class:`TubeParams` and ``info`` (``objective``, ``grad_norm``, ``terms``); returning
        True stops the run (status ``"interrupted"``).
    progress : bool
        Print a progress line to stderr at most twice a second.
    checkpoint_path : path, optional
        JSON checkpoint written atomically every ``checkpoint_every`` seconds and at the end.
    resume : bool
        Continue from ``checkpoint_path`` if it exists (the problem is rebuilt from the checkpoint's
        initial parameters, so every term's reference data is unchanged).

    Returns
    -------
    OptimizeResult
    """
    t_start = time.perf_counter()
    if not isinstance(stage, Stage):
        raise InvalidInputError(f"stage: expected Stage, received {type(stage).__name__}")
    initial = params
    x_start = None
    done_iterations, done_evaluations, history = 0, 0, []
    ckpt_path = None if checkpoint_path is None else Path(checkpoint_path)
    if resume and ckpt_path is not None and ckpt_path.exists():
        data = load_checkpoint(ckpt_path)
        if data["stage"] != stage.to_dict():
            raise InvalidInputError(f"checkpoint {str(ckpt_path)!r} belongs to a different stage "
                                    f"({data['stage'].get('name')!r}); remove it or resume=False")
        if data["initial_params"] != params.to_dict():
            raise InvalidInputError(f"checkpoint {str(ckpt_path)!r} starts from other parameters than the ones "
                                    "given; remove it or resume=False")
        if "result" in data:
            return OptimizeResult.from_dict({**data["result"], "params": data["params"], "history": data["history"]})
        initial = TubeParams.from_dict(data["initial_params"])
        x_start = np.asarray(data["x"], dtype=float)
        done_iterations, done_evaluations = int(data["iteration"]), int(data["evaluations"])
        history = list(data["history"])

    problem = Problem(initial, stage)
    compile_s = problem.compile()
    x0 = problem.x0 if x_start is None else x_start
    if x0.shape != problem.x0.shape:
        raise InvalidInputError(f"checkpoint: {x0.size} free values, the stage has {problem.x0.size}")
    bar = _Progress(progress, stage.name, problem.term_names, problem.weights)

    state = {"evals": 0, "eval_time": 0.0, "nonfinite": 0, "best_f": np.inf, "best_x": x0.copy(),
             "best_values": None, "best_g": None, "last_g": np.zeros_like(x0), "cache": {}, "k": done_iterations,
             "last_ckpt": time.perf_counter(), "stopped": None}

    def fun(x):
        t0 = time.perf_counter()
        f, g, values = problem.value_and_grad(x)
        state["eval_time"] += time.perf_counter() - t0
        state["evals"] += 1
        if not (np.isfinite(f) and np.isfinite(g).all()):
            # back off: a huge value makes the line search shrink the step; keep a sane gradient
            state["nonfinite"] += 1
            big = abs(state["best_f"]) * 1e6 + 1e10 if np.isfinite(state["best_f"]) else 1e30
            return big, state["last_g"]
        state["last_g"] = g
        key = x.tobytes()
        state["cache"] = {key: (f, g, values)} | dict(list(state["cache"].items())[:3])
        if f < state["best_f"]:
            state["best_f"], state["best_x"], state["best_values"], state["best_g"] = f, x.copy(), values, g
        return f, g

    def on_iteration(intermediate_result):
        x = np.asarray(intermediate_result.x)
        hit = state["cache"].get(x.tobytes())
        if hit is None:
            f, g, values = problem.value_and_grad(x)
        else:
            f, g, values = hit
        state["k"] += 1
        k = state["k"]
        gnorm = float(np.linalg.norm(g))
        terms = problem.name_values(values)
        history.append({"iteration": k, "objective": float(f), "grad_norm": gnorm, "terms": terms,
                        "time_s": time.perf_counter() - t_start})
        bar.update(k, f, gnorm, values)
        if ckpt_path is not None and time.perf_counter() - state["last_ckpt"] >= checkpoint_every:
            _checkpoint(ckpt_path, problem, initial, x, k, done_evaluations + state["evals"], f, history)
            state["last_ckpt"] = time.perf_counter()
        if callback is not None:
            info = {"objective": float(f), "grad_norm": gnorm, "terms": terms}
            if callback(k, problem.params_from(x), info):
                state["stopped"] = "stopped by the callback"
                raise StopIteration

    max_iter = max(stage.max_iterations - done_iterations, 0)
    status, message = "failed", ""
    f0, g0, v0 = problem.value_and_grad(x0)
    state["best_f"], state["best_x"], state["best_values"], state["best_g"] = f0, x0.copy(), v0, g0
    if not np.isfinite(f0):
        status, message = "failed", "the objective is not finite at the initial parameters"
    elif max_iter == 0:
        status, message = "max_iterations", "no iterations left"
    else:
        t_solve = time.perf_counter()
        try:
            with single_threaded_blas():
                res = minimize(fun, x0, jac=True, method="L-BFGS-B", callback=on_iteration,
                               options={"maxiter": max_iter, "maxfun": max(15000, 20 * max_iter),
                                        "gtol": stage.gtol, "ftol": stage.ftol, "maxcor": 10})
            message = str(res.message)
            if state["stopped"]:
                status, message = "interrupted", state["stopped"]
            elif res.status == 0:
                status = "converged"
            elif res.status == 1:
                status = "max_iterations"
            elif "ABNORMAL" in message.upper():
                # the line search found no lower point: judge the best state by its gradient
                status, message = abnormal_status(float(state["best_f"]), state["best_g"], stage.gtol)
            else:
                status = "failed"
        except KeyboardInterrupt:
            status, message = "interrupted", "interrupted (Ctrl-C); keeping the best state"
        state["solve_s"] = time.perf_counter() - t_solve
    if state["nonfinite"]:
        message += f"; {state['nonfinite']} non-finite evaluation(s) backed off"
    x_best = state["best_x"]
    values = state["best_values"]
    final_params = problem.params_from(x_best)
    f_best = float(state["best_f"])
    bar.update(state["k"], f_best, float(np.linalg.norm(state["last_g"])), values, force=True)
    evals = state["evals"]
    result = OptimizeResult(
        params=final_params, status=status, message=message, iterations=state["k"],
        evaluations=done_evaluations + evals + 1, compile_s=compile_s, time_s=time.perf_counter() - t_start,
        objective=f_best, terms=problem.name_values(values), history=history,
        eval_ms=1e3 * state["eval_time"] / max(evals, 1), nonfinite_evaluations=state["nonfinite"], stage=stage.name,
        solve_s=state.get("solve_s", 0.0), initial_objective=float(f0), initial_terms=problem.name_values(v0))
    if ckpt_path is not None:
        # an interrupted run stays resumable; a finished one is returned as it is on resume
        done = None if status == "interrupted" else result.summary()
        _checkpoint(ckpt_path, problem, initial, x_best, state["k"], result.evaluations, f_best, history, done=done)
    return result


def _stage_checkpoint(path, index: int):
    if path is None:
        return None
    p = Path(path)
    return p.with_name(f"{p.stem}-{index}{p.suffix or '.json'}")


def run_stages(params: TubeParams, stages: list[Stage], **kwargs) -> list[OptimizeResult]:
    """Run stages in order, each starting from the previous result's parameters.

    ``kwargs`` go to :func:`optimize`; a ``checkpoint_path`` ``run.json`` becomes
    ``run-0.json``, ``run-1.json``, ... one per stage. A stage ending ``"interrupted"`` or
    ``"failed"`` stops the sequence.
    """
    path = kwargs.pop("checkpoint_path", None)
    results = []
    current = params
    for k, stage in enumerate(stages):
        r = optimize(current, stage, checkpoint_path=_stage_checkpoint(path, k), **kwargs)
        results.append(r)
        current = r.params
        if r.status in ("interrupted", "failed"):
            break
    return results
