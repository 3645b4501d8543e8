"""The optimize tab's stages: presets, the stages of the design file, and the :class:`ctubes.optimize.Stage` built.

A stage is ``(variables, {term: weight}, {term: args}, max_iterations)``: from the design file's
``[[stages]]`` when it has them, else from the presets (one set for polygon tubes, one for line networks).

>>> stage_names(None, "tube")
['closure', 'closure_exact', 'c-tube']
>>> stage_spec(None, "line_network", "network-fit")[0]
['control_points', 'plane_normals', 'apex']
"""

from __future__ import annotations

import json

import numpy as np

from ctubes.core.metrics import closure_report
from ctubes.design.model import thaw
from ctubes.errors import FeatureUnavailableError, InvalidInputError

__all__ = ["TERM_NEEDS", "default_term_args", "inactive_terms", "parse_term_args", "term_args_hint",
           "NETWORK_PRESET_STAGES", "NETWORK_TERMS", "OPTIMIZE_UNAVAILABLE", "PRESET_STAGES", "WEIGHT_TERMS",
           "check_network_term", "make_stage", "optimize_params", "stage_names", "stage_spec", "stage_weights"]

#: Stages offered when the design file has none: (variables, {term: weight}).
PRESET_STAGES = {
    "closure": (["control_points"], {"target_fit": 1.0, "closure": 1.0}),
    "closure_exact": (["control_points"], {"target_fit": 1.0, "closure_exact": 1.0}),
    "c-tube": (["control_points", "plane_normals", "apex"],
               {"target_fit": 1.0, "closure": 1.0, "normal_smoothness": 0.1, "apex_smoothness": 0.1,
                "unit_normals": 1.0}),
}
#: Terms a line-network generatrix can be optimized with: each is a sum over gluing curves (vertices) or over
#: the directrix, so the graph's strips do not enter. The others measure the polygon's strips or cyclic order.
NETWORK_TERMS = ("target_fit", "pointwise_fit", "closure_exact", "gluing_edges", "normal_smoothness",
                 "apex_smoothness", "unit_normals", "diameter")
#: Stages offered for a line network when the design file has none.
NETWORK_PRESET_STAGES = {
    "network-fit": (["control_points", "plane_normals", "apex"],
                    {"target_fit": 1.0, "gluing_edges": 1.0, "normal_smoothness": 0.1, "apex_smoothness": 0.1,
                     "unit_normals": 1.0}),
    "closure_exact": PRESET_STAGES["closure_exact"],
}
#: Term names shown with a weight input, in the page's order.
WEIGHT_TERMS = ("target_fit", "pointwise_fit", "closure", "closure_exact", "gluing_edges", "normal_smoothness",
                "apex_smoothness", "unit_normals", "diameter", "surface", "orientation", "tangency",
                "quad_distance", "self_repulsion", "end_match")
#: Why Optimize is off for the single-tube kinds the explorer's optimizer does not model.
OPTIMIZE_UNAVAILABLE = {
    "cone_net": "Optimize is off for double cone-nets: the optimizer changes the usual tube's variables, not the "
                "cone-net's construction (apices and lengths). `ctubes run` optimizes the usual tube and builds "
                "the cone-net on its directrix.",
}


#: Terms that act only on one variable: with that variable not optimized by the stage their gradient is 0.
TERM_NEEDS = {"apex_smoothness": "apex", "normal_smoothness": "plane_normals", "unit_normals": "plane_normals"}


def inactive_terms(variables) -> dict[str, str]:
    """``{term: why}`` for the terms of :data:`WEIGHT_TERMS` that cannot act on the stage's ``variables``.

    >>> inactive_terms(["control_points"])["apex_smoothness"]
    'apex is not optimized by this stage'
    """
    return {t: f"{v} is not optimized by this stage" for t, v in TERM_NEEDS.items() if v not in variables}


def term_args_hint(name: str) -> str:
    """One line per argument of term ``name``, from the term registry (type, required or default, doc)."""
    from ctubes.optimize.terms import TERMS

    info = TERMS[name]
    parts = [f"{k} ({a.type}; {'required' if a.required else f'default {a.default!r}'}): {a.doc}"
             for k, a in info.args.items()]
    return f"{name}, {info.equation}: {info.summary}. Arguments as JSON: " + "; ".join(parts)


def default_term_args(design, tube) -> dict[str, dict]:
    """Arguments that let every term with required arguments run on ``tube`` at once (the page's args boxes).

    A quad pair across the tube for tangency and quad_distance, the tube's generatrix size as the distances,
    the first quad's up direction for orientation and a ground plane under the tube for the surface term.
    """
    V = np.asarray(tube.vertices)
    X = np.asarray(tube.directrix)
    r = float(np.linalg.norm(V[0] - X[0], axis=-1).mean()) or float(design.radius)
    far = int(np.argmax(np.linalg.norm(X[:-1] - X[0], axis=1)))
    lo, hi = V.reshape(-1, 3).min(axis=0), V.reshape(-1, 3).max(axis=0)
    z = float(lo[2]) - r
    ground = [[float(lo[0]), float(lo[1]), z], [float(hi[0]), float(lo[1]), z], [float(hi[0]), float(hi[1]), z],
              [float(lo[0]), float(hi[1]), z]]
    return {
        "surface": {"vertices": ground, "faces": [[0, 1, 2], [0, 2, 3]], "curves": [0, 1]},
        "orientation": {"strip": 0, "quads": [0], "directions": [0.0, 0.0, 1.0]},
        "tangency": {"quad_a": [0, 0], "quad_b": [0, far], "opposite": True},
        "quad_distance": {"quad_a": [0, 0], "quad_b": [0, far], "distance": 2.0 * r},
        "self_repulsion": {"distance": 2.0 * r},
    }


def parse_term_args(name: str, text: str) -> dict:
    """The "<name> args" box: a JSON table of the term's arguments."""
    try:
        args = json.loads(text) if str(text).strip() else {}
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{name} args: expected a JSON table such as {{\"distance\": 0.1}}, received "
                                f"{text!r} ({exc.msg})") from None
    if not isinstance(args, dict):
        raise InvalidInputError(f"{name} args: expected a JSON table {{...}}, received {text!r}")
    return args


def _presets(kind: str) -> dict:
    return NETWORK_PRESET_STAGES if kind == "line_network" else PRESET_STAGES


def _file_stages(base):
    """``(name, stage table)`` of the design file's stages (unnamed ones are ``stage-<n>``)."""
    if base is None:
        return []
    return [(s.get("name") or f"stage-{n + 1}", s) for n, s in enumerate(base.stages)]


def stage_names(base, kind: str) -> list[str]:
    """The design file's stages, then the presets of ``kind`` not named like one of them."""
    names = [name for name, _ in _file_stages(base)]
    return names + [n for n in _presets(kind) if n not in names]


def stage_spec(base, kind: str, name: str) -> tuple[list[str], dict[str, float], dict[str, dict], int | None]:
    """Variables, default weights, term args and max iterations (None for a preset) of stage ``name``."""
    for stage_name, s in _file_stages(base):
        if stage_name == name:
            weights = {t["name"]: float(t["weight"]) for t in s["terms"]}
            args = {t["name"]: thaw(t.get("args") or {}) for t in s["terms"]}
            return list(s["variables"]), weights, args, int(s.get("max_iterations", 200))
    variables, weights = _presets(kind)[name]
    return list(variables), dict(weights), {}, None


def stage_weights(base, kind: str, name: str) -> tuple[dict[str, float], int | None]:
    """A weight for every term of :data:`WEIGHT_TERMS` (0 when the stage lacks it) and the stage's iterations."""
    _, weights, _, iterations = stage_spec(base, kind, name)
    return {t: float(weights.get(t, 0.0)) for t in WEIGHT_TERMS}, iterations


def check_network_term(name: str, args: dict) -> None:
    """Refuse a term that would measure a line network's vertices as a polygon's strips (see NETWORK_TERMS)."""
    if name not in NETWORK_TERMS:
        raise FeatureUnavailableError(
            f"optimize: term {name!r} measures the strips of a polygon generatrix, not of this line network; "
            f"set its weight to 0 (terms for line networks: {', '.join(NETWORK_TERMS)})")
    if int(args.get("shift", 0)) != 0:
        raise FeatureUnavailableError(f"optimize: {name}.shift = {args['shift']} matches graph vertex i with "
                                      f"i + shift, which is no symmetry of the graph; expected 0")


def make_stage(page, tube, base, max_iterations: int):
    """The :class:`ctubes.optimize.Stage` of the page's Design: the stage the view selects, its terms of weight
    > 0 with their arguments, the Design's symmetry and the iteration limit.

    Parameters
    ----------
    page : ctubes.explorer.design.Page
    tube : ctubes.Tube
        The design's tube (``closure_exact`` without a shift matches its best shift).
    base : ctubes.design.Design or None
        The design file (kept for the callers; the page's Design holds the stage).
    max_iterations : int
    """
    try:
        from ctubes.design.build import symmetry
        from ctubes.optimize import Stage, Term
    except ImportError as exc:
        raise FeatureUnavailableError(f"optimization is not available: {exc}") from None
    spec = page.stage_spec
    if spec is None:
        raise FeatureUnavailableError(f"optimize: the design has no stage {page.stage!r}")
    network = page.kind == "line_network"
    terms = []
    for t in spec.terms:
        if t.weight <= 0:
            continue
        a = {k: _plain(v) for k, v in t.args.items()}
        if network:
            check_network_term(t.name, a)
        elif t.name == "closure_exact" and "shift" not in a and tube.closed_directrix:
            a["shift"] = int(closure_report(tube.vertices)["best_shift"])
        terms.append(Term(t.name, float(t.weight), a))
    if not terms:
        raise FeatureUnavailableError("optimize: every term weight is 0; give at least one term a weight")
    return Stage(name=page.stage, variables=list(spec.variables), terms=terms, symmetry=symmetry(page.design),
                 max_iterations=int(max_iterations))


def _plain(value):
    return thaw(value)


def optimize_params(page, tube, stage):
    """The optimizer's start: the Design's parameters, with the tube's plane normals and unit apices filled in
    when the stage optimizes them and the Design leaves them implicit."""
    from ctubes.design.build import tube_params

    params = tube_params(page.design)
    if "plane_normals" in stage.variables and params.plane_normals is None:
        params = params.replace(plane_normals=np.array(tube.plane_normals))
    if "apex" in stage.variables and params.apex is None:
        params = params.replace(apex=np.ones(params.M))
    return params
