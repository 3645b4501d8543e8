"""Everything about a design that can be known before optimizing, checked by ``ctubes check`` and ``ctubes run``.

The loader (:mod:`ctubes.design.load`) checks the file's structure, types, ranges and cross-key rules.
:func:`preflight` goes one step further, on the built objects: the initial tube must be constructible
with strips of non-zero width, a declared symmetry must map the declared curve onto itself
(:func:`ctubes.optimize.symmetry.resolve`, section 4.2), and every stage's problem must set up (term
arguments, indices, frozen entries) exactly as the optimizer will set it up. What it finds is a
:class:`ctubes.errors.DesignError` naming the file and the key path, so a run refuses with exit 2
before any work instead of failing with exit 3 after it.

>>> from ctubes.design import load_design
>>> info = preflight(load_design("trefoil-lamp"))
>>> info["symmetry"]["order"], info["symmetry"]["step"], info["symmetry"]["mismatch"] < 1e-12
(3, 1, True)
"""

from __future__ import annotations

import numpy as np

from ctubes.design import build
from ctubes.errors import CTubeError, DesignError

__all__ = ["MAX_COORDINATE", "preflight", "symmetry_report"]

#: Largest coordinate of the initial directrix (design units): beyond it squared lengths overflow.
MAX_COORDINATE = 1e100

# What a term's preparation can raise on bad arguments besides CTubeError (numpy conversions of odd values).
_BAD_ARGUMENT = (CTubeError, TypeError, ValueError, OverflowError, IndexError, KeyError, ZeroDivisionError)


def preflight(design) -> dict:
    """Check what a run would fail on; return what ``ctubes check`` reports.

    Parameters
    ----------
    design : ctubes.design.model.Design

    Returns
    -------
    dict
        ``symmetry``: None or :func:`symmetry_report`; ``narrowest_strip``: the shortest ruling of the
        initial tube, in design units.

    Raises
    ------
    DesignError
        Naming the design's source, the key path and what was expected.
    """
    label = design.source
    Q = _control_points(design, label)
    params = _params(design, label)
    narrowest = _check_tube(design, params, label)
    report = symmetry_report(design, Q, params.closed)
    for n, stage in enumerate(build.stages(design) if design.stages else []):
        _check_stage(design, n, stage, params, label)
    return {"symmetry": report, "narrowest_strip": narrowest}


def _control_points(design, label: str) -> np.ndarray:
    try:
        with np.errstate(all="ignore"):
            Q, _ = build.control_points(design)
    except CTubeError as exc:
        raise DesignError(label, [("directrix", str(exc))]) from None
    big = float(np.max(np.abs(Q))) if np.isfinite(Q).all() else float("inf")
    if not big <= MAX_COORDINATE:
        key = "directrix.scale" if design.directrix.scale > 1 else "directrix"
        raise DesignError(label, [(key, f"the initial curve reaches a coordinate of {big:.3g} (scale "
                                        f"{design.directrix.scale:g}); expected at most {MAX_COORDINATE:g}: lengths "
                                        "and areas of the tube would overflow")])
    return Q


def _params(design, label: str):
    try:
        return build.tube_params(design)
    except CTubeError as exc:
        text = str(exc)
        name = text.partition(":")[0]
        key = f"state.{name}" if design.state and name in design.state else "directrix"
        raise DesignError(label, [(key, text)]) from None


def _check_tube(design, params, label: str) -> float:
    """Build the initial tube; its shortest ruling (a zero-length one makes a strip that cannot be unrolled)."""
    key = "state" if design.state else "tube"
    try:
        with np.errstate(all="ignore"):
            tube = params.tube()
    except CTubeError as exc:
        raise DesignError(label, [(key, f"the initial tube cannot be built: {exc}")]) from None
    strips = np.asarray(tube.strips())
    rulings = np.linalg.norm(strips[:, :, 1] - strips[:, :, 0], axis=-1)
    scale = float(np.max(np.ptp(tube.vertices.reshape(-1, 3), axis=0)))
    if not np.isfinite(rulings).all() or not scale > 0:
        raise DesignError(label, [(key, "the initial tube has non-finite vertices")])
    shortest = float(rulings.min())
    if shortest <= 1e-9 * scale:
        s, j = np.unravel_index(int(np.argmin(rulings)), rulings.shape)
        why = ("an apex value of 0 puts the cone apex on the directrix" if params.apex is not None
               and np.any(np.asarray(params.apex) == 0) else "two profile vertices coincide, or the apex is on the "
               "directrix")
        where = "state.apex" if design.state and "apex" in design.state else (
            "tube.apex" if design.tube.apex == 0 else "generatrix")
        raise DesignError(label, [(where, f"strip {s} of the initial tube has zero width at directrix vertex {j} "
                                          f"({why}); such a strip cannot be unrolled or cut")])
    return shortest


def symmetry_report(design, Q=None, closed=None) -> dict | None:
    """The symmetry the run will impose, and how far the declared curve is from it.

    Returns
    -------
    dict or None
        ``kind``, ``order``, ``step`` (the turn per index shift, in units of 360/n degrees),
        ``mismatch`` (largest distance of a control point from its symmetric image, over the
        bounding-box diagonal) and ``distance`` (largest distance between the declared and the
        symmetrized initial directrix, design units); None without ``[symmetry]``.

    Raises
    ------
    DesignError
        When a stage imposes the symmetry and no rotation step (or the mirror) maps the curve onto itself.
    """
    from ctubes.core.spline import sampling_matrix
    from ctubes.optimize.symmetry import check_symmetric_start, control_point_expansion, resolve

    sym = build.symmetry(design)
    if sym is None:
        return None
    if Q is None:
        Q, closed = build.control_points(design)
    try:
        best, mismatch = resolve(sym, Q, closed)
        e = control_point_expansion(best, len(Q), closed)
    except CTubeError as exc:
        raise DesignError(design.source, [("symmetry", str(exc).removeprefix("symmetry: "))]) from None
    Qs = e.apply_numpy(Q[e.rep])
    S = np.asarray(sampling_matrix(len(Q), design.directrix.M, closed))
    distance = float(np.linalg.norm(S @ Qs - S @ Q, axis=1).max())
    used = [s for s in design.stages if s.symmetry]
    if used:
        try:
            if any("control_points" in s.variables for s in used):
                check_symmetric_start(best, mismatch)
            elif mismatch > 1e-9:
                raise CTubeError(f"symmetry: the directrix is off its {sym.kind} images by {mismatch:.2e} of the "
                                 "bounding-box diagonal and no stage frees the control points to symmetrize it")
        except CTubeError as exc:
            raise DesignError(design.source, [("symmetry", str(exc).removeprefix("symmetry: "))]) from None
    return {"kind": best.kind, "order": best.order if best.kind == "rotation" else 2,
            "step": best.step if best.kind == "rotation" else None, "mismatch": float(mismatch),
            "distance": distance}


def _check_stage(design, n: int, stage, params, label: str) -> None:
    """Set the stage's problem up as the optimizer will (not compiled); a failure names the stage's key."""
    from ctubes.optimize.objective import Problem

    try:
        with np.errstate(all="ignore"):
            Problem(params, stage)
    except _BAD_ARGUMENT as exc:
        raise DesignError(label, [(_stage_key(design, n, str(exc)), str(exc))]) from None


def _stage_key(design, n: int, message: str) -> str:
    """The key path a stage's setup error is about: ``stages[n].terms[m].args.<arg>`` when it names a term."""
    head = message.partition(":")[0].strip()
    if head.startswith("term "):
        head = head.removeprefix("term ").strip("'\"")
    name, _, arg = head.partition(".")
    if name == "symmetry":
        return "symmetry"
    if name == "freeze":
        return f"stages[{n}].freeze" + (f".{arg}" if arg else "")
    for m, term in enumerate(design.stages[n].terms):
        if term.name == name:
            return f"stages[{n}].terms[{m}]" + (f".args.{arg}" if arg and arg in term.args else ".args")
    return f"stages[{n}]"
