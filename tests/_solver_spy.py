"""What the tube stage solver hands the L-BFGS-B driver: a spy on ``solver.minimize_lbfgsb``."""

from __future__ import annotations

from ctubes.optimize import solver


def spy_on_driver_options(monkeypatch, *names) -> dict:
    """Record ``SolveOptions`` fields ``names`` of every driver call into the returned dict (the last call's)."""
    captured = {}
    real = solver.minimize_lbfgsb

    def spy(problem, options, x0, minimizer):
        captured.update({name: getattr(options, name) for name in names})
        return real(problem, options, x0, minimizer=minimizer)

    monkeypatch.setattr(solver, "minimize_lbfgsb", spy)
    return captured
