"""One network stage on the shared stage solver (:func:`ctubes.optimize.solver.solve_stage`)."""

from __future__ import annotations

from collections.abc import Callable

from ctubes.network.problem import NetworkProblem, NetworkState
from ctubes.network.spec import NetworkSpec
from ctubes.optimize.solver import OptimizeResult, solve_stage
from ctubes.optimize.stage import Stage

__all__ = ["optimize_network"]


def optimize_network(spec: NetworkSpec, stage: Stage, state: NetworkState, *, progress: bool = True,
                     callback: Callable | None = None, stream=None, checkpoint_path=None, resume: bool = False,
                     checkpoint_every: float | None = None) -> OptimizeResult:
    """Minimize one network stage's objective from ``state``.

    Parameters
    ----------
    spec : NetworkSpec
    stage : Stage
        A ``kind = "network"`` stage (:func:`ctubes.network.spec.network_stage`).
    state : NetworkState
        Values of everything: the free variables start here, the others stay fixed.
    progress : bool
        Progress line on ``stream`` (stderr) at most twice a second.
    callback : callable, optional
        ``callback(iteration, state, info) -> bool | None`` with the current :class:`NetworkState`;
        True stops (status ``interrupted``).
    checkpoint_path, resume, checkpoint_every
        As in :func:`ctubes.optimize.optimize`: a JSON checkpoint to continue an interrupted stage from, written
        every ``checkpoint_every`` seconds (default :data:`ctubes.optimize.solver.CHECKPOINT_EVERY`, 5 s).

    Returns
    -------
    OptimizeResult
        ``params`` (also ``state``) is the best :class:`NetworkState`.
    """
    return solve_stage(lambda initial: NetworkProblem(spec, stage, initial), state, stage, callback=callback,
                       progress=progress, checkpoint_path=checkpoint_path, resume=resume,
                       checkpoint_every=checkpoint_every, stream=stream, backoff_gradient="best")
