"""Algorithm 2: one stage on the shared L-BFGS-B driver, with progress lines and checkpoints.

:func:`solve_stage` serves every kind of problem (a tube's :class:`ctubes.optimize.Problem`, a network's
:class:`ctubes.network.NetworkProblem`); :func:`optimize` is its single-tube entry point.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from ctubes.errors import InvalidInputError
from ctubes.io.atomic import atomic_write_text
from ctubes.optimize.driver import (
    DEFAULT_MAXCOR,
    SolveOptions,
    abnormal_status,  # noqa: F401  (public here, as before the driver existed)
    minimize_lbfgsb,
)
from ctubes.optimize.objective import Problem
from ctubes.optimize.params import TubeParams
from ctubes.optimize.precondition import smoothing_transform
from ctubes.optimize.stage import Stage

__all__ = ["CHECKPOINT_EVERY", "CHECKPOINT_VERSION", "LBFGS", "LbfgsSettings", "load_checkpoint", "optimize",
           "OptimizeResult", "run_stages", "solve_stage"]

CHECKPOINT_VERSION = 1
#: Seconds between two checkpoints of a running stage: a ``kill -9`` loses at most this much work (plus the
#: iteration under way); ``--resume`` continues from the last one. Read at each call, so it can be changed.
CHECKPOINT_EVERY = 5.0


@dataclass(frozen=True)
class LbfgsSettings:
    """How L-BFGS-B runs a stage: its memory and the changes of variables it runs on.

    Attributes
    ----------
    maxcor : int
        L-BFGS memory (scipy's ``maxcor``).
    block_scaling : bool
        Scale the problem's variable blocks (``problem.blocks``, each with ``offset`` and ``size``) to equal
        initial gradient RMS (:func:`ctubes.optimize.driver.block_scales`).
    smoothing : bool
        Run a tube's free plane normals on the smoothing preconditioner of
        :func:`ctubes.optimize.precondition.smoothing_transform` (when the stage smooths them, eq. (10)).
    smoothed_maxcor : int
        L-BFGS memory of the stages that run on that preconditioner. With it the long waves of the smoothness no
        longer set the pace; the closure's few stiff directions and their coupling to the normals do, and more
        correction pairs capture them. Measured on Table 1 (memory 10 -> 50): Fig. 9 (3) J after 214 iterations
        1.49e-3 -> 1.10e-3, at its cap of 1000 1.04e-3 -> 9.6e-4; Fig. 12's rows 0.5-0.8x the iterations at the
        same J; Fig. 11 at the same J in fewer iterations. (Memory 50 everywhere stalled Fig. 9 (2) and broke
        Fig. 10's fold-over check; those stages have no transform.)
    """

    maxcor: int = DEFAULT_MAXCOR
    block_scaling: bool = True
    smoothing: bool = True
    smoothed_maxcor: int = 50


#: The settings of every tube stage :func:`optimize` runs; read at each call (tests and benchmarks replace it).
LBFGS = LbfgsSettings()
#: What :func:`solve_stage` uses when given none (a network stage): scipy's plain L-BFGS-B.
_PLAIN = LbfgsSettings(block_scaling=False, smoothing=False)


@dataclass
class OptimizeResult:
    """Outcome of one stage: :func:`optimize` (a tube) or :func:`ctubes.network.optimize_network` (a network).

    Attributes
    ----------
    params : TubeParams or ctubes.network.NetworkState
        Final (best) values of every variable: the state the problem was built from, at the best point.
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
    num_variables : int
        Free values of the stage.
    """

    params: Any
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
    num_variables: int = 0

    @property
    def state(self):
        """``params`` under the name a network uses for its variables."""
        return self.params

    def summary(self) -> dict:
        """JSON-able summary without the history."""
        return {"stage": self.stage, "status": self.status, "message": self.message, "iterations": self.iterations,
                "evaluations": self.evaluations, "compile_s": self.compile_s, "time_s": self.time_s,
                "eval_ms": self.eval_ms, "num_variables": self.num_variables, "objective": self.objective,
                "terms": dict(self.terms), "nonfinite_evaluations": self.nonfinite_evaluations,
                "solve_s": self.solve_s, "initial_objective": self.initial_objective,
                "initial_terms": dict(self.initial_terms)}

    def to_dict(self) -> dict:
        return {**self.summary(), "params": self.params.to_dict(), "history": list(self.history)}

    @classmethod
    def from_dict(cls, data: dict, state_type=TubeParams) -> OptimizeResult:
        """Inverse of :meth:`to_dict`; ``state_type`` reads ``params`` (``TubeParams`` or ``NetworkState``)."""
        data = dict(data)
        data["params"] = state_type.from_dict(data["params"])
        return cls(**data)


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


def _checkpoint(path: Path, problem, initial, x, iteration, evaluations, objective, history, done=None):
    data = {"version": CHECKPOINT_VERSION, "stage": problem.stage.to_dict(), "initial_params": initial.to_dict(),
            "x": np.asarray(x, dtype=float).tolist(), "iteration": int(iteration), "evaluations": int(evaluations),
            "objective": float(objective), "history": history, "params": problem.params_from(x).to_dict()}
    if done is not None:
        data["result"] = done
    atomic_write_text(path, json.dumps(data))


def load_checkpoint(path) -> dict:
    """Read a checkpoint written by :func:`optimize` (or :func:`ctubes.network.optimize_network`)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InvalidInputError(f"checkpoint {str(path)!r}: could not be read ({exc})") from None
    if not isinstance(data, dict) or data.get("version") != CHECKPOINT_VERSION:
        raise InvalidInputError(f"checkpoint {str(path)!r}: not a ctubes checkpoint of version {CHECKPOINT_VERSION}")
    return data


@dataclass
class _Resumed:
    """Where a stage starts: from its initial state, or from a checkpoint of an earlier call."""

    initial: Any
    x: np.ndarray | None = None
    iterations: int = 0
    evaluations: int = 0
    history: list = field(default_factory=list)
    finished: OptimizeResult | None = None


def _resume(path: Path | None, resume: bool, initial, stage) -> _Resumed:
    if not (resume and path is not None and path.exists()):
        return _Resumed(initial)
    data = load_checkpoint(path)
    if data["stage"] != stage.to_dict():
        raise InvalidInputError(f"checkpoint {str(path)!r} belongs to a different stage "
                                f"({data['stage'].get('name')!r}); remove it or resume=False")
    if data["initial_params"] != initial.to_dict():
        raise InvalidInputError(f"checkpoint {str(path)!r} starts from other parameters than the ones "
                                "given; remove it or resume=False")
    state_type = type(initial)
    if "result" in data:
        done = OptimizeResult.from_dict({**data["result"], "params": data["params"], "history": data["history"]},
                                        state_type)
        return _Resumed(initial, finished=done)
    return _Resumed(state_type.from_dict(data["initial_params"]), np.asarray(data["x"], dtype=float),
                    int(data["iteration"]), int(data["evaluations"]), list(data["history"]))


def _blocks(problem) -> list[slice]:
    """The slices of ``x`` that hold each free variable of a tube problem."""
    return [slice(b.offset, b.offset + b.size) for b in problem.blocks if b.size]


def _variables_options(problem, lbfgs: LbfgsSettings) -> dict:
    """The :class:`SolveOptions` fields ``lbfgs`` asks for: memory, blocks and transforms."""
    transform = smoothing_transform(problem) if lbfgs.smoothing else None
    return {"maxcor": lbfgs.maxcor if transform is None else lbfgs.smoothed_maxcor,
            "blocks": _blocks(problem) if lbfgs.block_scaling else None,
            "transforms": None if transform is None else [transform]}


def solve_stage(make_problem: Callable, initial, stage, *, callback: Callable | None = None, progress: bool = True,
                checkpoint_path=None, resume: bool = False, checkpoint_every: float | None = None, stream=None,
                backoff_gradient: str = "last", minimizer: Callable = minimize, lbfgs: LbfgsSettings | None = None
                ) -> OptimizeResult:
    """Minimize one stage of any problem (Algorithm 2): compile, drive L-BFGS-B, checkpoint, report.

    Parameters
    ----------
    make_problem : callable
        ``make_problem(initial) -> problem``: a :class:`ctubes.optimize.driver.DriverProblem` that also has
        ``stage``, ``compile() -> seconds`` and ``params_from(x)`` (the state at ``x``, with ``to_dict``).
    initial : TubeParams or NetworkState
        The state the stage starts from (``type(initial).from_dict`` reads a checkpoint's).
    stage : Stage
    callback, progress, checkpoint_path, resume, checkpoint_every
        As in :func:`optimize`.
    stream : file, optional
        Where progress lines go (stderr).
    backoff_gradient : {"last", "best"}
        See :class:`ctubes.optimize.driver.SolveOptions`.
    lbfgs : LbfgsSettings, optional
        Memory and preconditioning (default: scipy's plain L-BFGS-B, memory 10, no change of variables).

    Returns
    -------
    OptimizeResult
    """
    t_start = time.perf_counter()
    every = CHECKPOINT_EVERY if checkpoint_every is None else float(checkpoint_every)
    ckpt_path = None if checkpoint_path is None else Path(checkpoint_path)
    start = _resume(ckpt_path, resume, initial, stage)
    if start.finished is not None:
        return start.finished
    problem = make_problem(start.initial)
    compile_s = problem.compile()
    x0 = problem.x0 if start.x is None else start.x
    if x0.shape != problem.x0.shape:
        raise InvalidInputError(f"checkpoint: {x0.size} free values, the stage has {problem.x0.size}")
    bar = _Progress(progress, stage.name, problem.term_names, problem.weights, stream)
    last_ckpt = [time.perf_counter()]

    def save_checkpoint(k, x, f, values, evaluations):
        if ckpt_path is not None and time.perf_counter() - last_ckpt[0] >= every:
            # counts the evaluations L-BFGS-B asked for, as checkpoints always have
            _checkpoint(ckpt_path, problem, start.initial, x, k, start.evaluations + evaluations - 1, f,
                        start.history)
            last_ckpt[0] = time.perf_counter()

    options = SolveOptions(
        max_iterations=max(stage.max_iterations - start.iterations, 0), gtol=stage.gtol, ftol=stage.ftol,
        on_iteration=save_checkpoint, progress=lambda k, f, gnorm, values, terms: bar.update(k, f, gnorm, values),
        should_stop=lambda k, x, info: callback is not None and callback(k, problem.params_from(x), info),
        first_iteration=start.iterations, history=start.history, t_start=t_start, backoff_gradient=backoff_gradient,
        **_variables_options(problem, _PLAIN if lbfgs is None else lbfgs))
    run = minimize_lbfgsb(problem, options, x0, minimizer=minimizer)
    bar.update(run.iterations, run.f_best, float(np.linalg.norm(run.last_g)), run.values_best, force=True)
    result = OptimizeResult(
        params=problem.params_from(run.x_best), status=run.status, message=run.message, iterations=run.iterations,
        evaluations=start.evaluations + run.evaluations, compile_s=compile_s, time_s=time.perf_counter() - t_start,
        objective=run.f_best, terms=problem.name_values(run.values_best), history=start.history,
        eval_ms=run.eval_ms, nonfinite_evaluations=run.nonfinite, stage=stage.name, solve_s=run.solve_s,
        initial_objective=run.f0, initial_terms=problem.name_values(run.values0), num_variables=int(x0.size))
    if ckpt_path is not None:
        # an interrupted run stays resumable; a finished one is returned as it is on resume
        done = None if run.status == "interrupted" else result.summary()
        _checkpoint(ckpt_path, problem, start.initial, run.x_best, run.iterations, result.evaluations,
                    run.f_best, start.history, done=done)
    return result


def optimize(params: TubeParams, stage: Stage, *, callback: Callable | None = None, progress: bool = True,
             checkpoint_path=None, resume: bool = False, checkpoint_every: float | None = None) -> OptimizeResult:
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
        JSON checkpoint written atomically every ``checkpoint_every`` seconds (default :data:`CHECKPOINT_EVERY`,
        5 s) and at the end.
    resume : bool
        Continue from ``checkpoint_path`` if it exists (the problem is rebuilt from the checkpoint's
        initial parameters, so every term's reference data is unchanged).

    Returns
    -------
    OptimizeResult
    """
    if not isinstance(stage, Stage):
        raise InvalidInputError(f"stage: expected Stage, received {type(stage).__name__}")
    return solve_stage(lambda initial: Problem(initial, stage), params, stage, callback=callback, progress=progress,
                       checkpoint_path=checkpoint_path, resume=resume, checkpoint_every=checkpoint_every,
                       minimizer=minimize, lbfgs=LBFGS)  # looked up here so tests can patch them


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
