"""The design-file schema as data, and the validator that walks it.

A design file is TOML. Its keys are described once, here, by a tree of
:class:`Key` entries; the validator, the defaults and ``docs/design-files.md``
all come from this tree, so they cannot disagree.

>>> from ctubes.design.schema import validate
>>> doc = validate({"directrix": {"curve": "trefoil"}}, source="x.toml")
>>> doc["directrix"]["K"], doc["generatrix"]["sides"]
(18, 3)
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Any

from ctubes.errors import DesignError

__all__ = [
    "DESIGN_KEYS", "did_you_mean", "Key", "NETWORK_SCHEMA", "NETWORK_STAGE_KEYS", "NETWORK_STATE", "NETWORK_VARIABLES",
    "NETWORK_WEIGHTS", "REQUIRED", "SCHEMA", "STAGE_KEYS", "TERM_KEYS", "UNIT_FIELDS", "validate", "VARIABLES", "walk",
]

REQUIRED = object()

#: Upper limits of the sizes a design may ask for, checked by the validator before anything is allocated
#: (``M = 10**7`` or ``sides = 10**6`` would exhaust the memory). Documented in docs/design-files.md.
LIMITS = {"K": 1000, "M": 10000, "sides": 64, "max_iterations": 100000, "smooth_samples": 100000,
          "folding_steps": 1000, "folding_frames": 200, "image_pixels": 4096, "network_K": 100, "network_M": 1000,
          "points": 100000}


@dataclass(frozen=True)
class Key:
    """One key of the schema.

    ``kind`` is one of ``string``, ``integer``, ``float``, ``boolean``, ``choice``,
    ``float-or-list``, ``strings``, ``integers``, ``floats``, ``array`` (nested numeric
    lists), ``table`` (``children`` fixed), ``tables`` (array of tables with
    ``children``), ``free-table`` (any keys, checked elsewhere), ``any``.
    """

    name: str
    kind: str
    doc: str
    default: Any = None
    choices: tuple = ()
    minimum: float | None = None
    exclusive_minimum: bool = False
    maximum: float | None = None
    children: tuple[Key, ...] = field(default_factory=tuple)

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def type_text(self) -> str:
        text = {
            "string": "string", "integer": "integer", "float": "number", "boolean": "boolean",
            "choice": "one of " + ", ".join(f'"{c}"' for c in self.choices),
            "float-or-list": "number or list of numbers",
            "strings": "list of strings", "integers": "list of integers", "floats": "list of numbers",
            "array": "array of numbers", "table": "table", "tables": "array of tables", "free-table": "table",
            "any": "any",
        }[self.kind]
        if self.minimum is not None or self.maximum is not None:
            lo = "" if self.minimum is None else (f"> {self.minimum:g}" if self.exclusive_minimum
                                                  else f">= {self.minimum:g}")
            hi = "" if self.maximum is None else f"<= {self.maximum:g}"
            text += " (" + ", ".join(s for s in (lo, hi) if s) + ")"
        return text


def _k(name, kind, doc, default=None, **kw) -> Key:
    if "children" in kw:
        kw["children"] = tuple(kw["children"])
    return Key(name, kind, doc, default, **kw)


TERM_KEYS = (
    _k("name", "string", "Objective term, one of the registry (see the term list below).", REQUIRED),
    _k("weight", "float", "Dimensionless weight; the paper's normalizations are applied by the term.", 1.0,
       minimum=0.0),
    _k("args", "free-table", "Arguments of the term, checked against the term's argument list.", {}),
)

STAGE_KEYS = (
    _k("name", "string", "Stage name, used for checkpoints and in the report.", ""),
    _k("variables", "strings", "Variables the stage frees: any of control_points, plane_normals, apex, theta, "
       "scale.", REQUIRED),
    _k("freeze", "free-table", "Entries held fixed, per variable: `{control_points = [0, -1]}` (negative indices "
       "count from the end).", {}),
    _k("terms", "tables", "Objective terms; `gluing_edges` (eq. (8)) is always added by the optimizer.",
       REQUIRED, children=TERM_KEYS),
    _k("symmetry", "boolean", "Apply the design's `[symmetry]` in this stage.", True),
    _k("max_iterations", "integer", "L-BFGS iteration limit.", 500, minimum=0, maximum=LIMITS["max_iterations"]),
    _k("gtol", "float", "Gradient-norm tolerance (Table 1: 1e-5).", 1e-5, minimum=0.0, exclusive_minimum=True),
    _k("ftol", "float", "Relative objective-reduction tolerance (Table 1: 1e-10).", 1e-10, minimum=0.0,
       exclusive_minimum=True),
)

UNIT_FIELDS = {"length": "units", "scale": "scale", "target_length": "target_length",
               "tube_radius": "tube_radius"}


def _fabrication_keys(units: bool = False) -> list[Key]:
    """Schema keys of the ``[fabrication]`` table, one per :class:`FabricationOptions` field.

    ``units``: also the size fields (``units``, ``scale``, ...), which a single-tube design sets in ``[units]``.
    """
    from ctubes.fabrication.options import FabricationOptions

    keys = []
    for name, info in FabricationOptions.FIELDS.items():
        if name in UNIT_FIELDS.values() and not units:
            continue
        default = info["default"]
        doc = info["doc"][:1].upper() + info["doc"][1:] + (f" ({info['unit']})." if info["unit"] else ".")
        if info["choices"]:
            keys.append(_k(name, "choice", doc, default, choices=tuple(info["choices"])))
        elif isinstance(default, bool):
            keys.append(_k(name, "boolean", doc, default))
        elif isinstance(default, int):
            keys.append(_k(name, "integer", doc, default))
        elif isinstance(default, float):
            keys.append(_k(name, "float", doc, default))
        elif isinstance(default, tuple):
            keys.append(_k(name, "strings", doc, list(default)))
        else:
            keys.append(_k(name, "string", doc, default))
    return keys


VARIABLES = ("control_points", "plane_normals", "apex", "theta", "scale")

DESIGN_KEYS = (
    _k("name", "string", "Short name; the run folder is `ctubes-out/<name>/`. Defaults to the file's stem.", ""),
    _k("title", "string", "One-line title shown by `ctubes examples` and in the report.", ""),
    _k("figure", "string", "Paper figure the design reproduces, if any.", ""),
    _k("description", "string", "Longer free text for the report.", ""),
)

SCHEMA = _k("design file", "table", "", children=[
    _k("design", "table", "What the design is.", {}, children=DESIGN_KEYS),
    _k("directrix", "table", "The curve the tube follows: exactly one of `curve`, `points` or `file`.", REQUIRED,
       children=[
           _k("curve", "string", "Built-in curve: trefoil, figure_eight, torus_knot, helix, circle, ellipse, "
              "zigzag_trefoil, klein_bottle, bridge, enneper_boundary.", ""),
           _k("params", "free-table", "Parameters of the built-in curve (e.g. `{p = 2, q = 7}` for torus_knot).",
              {}),
           _k("points", "array", "Inline polyline, a list of [x, y, z].", None),
           _k("file", "string", "Polyline file (OBJ `v`/`l` lines, CSV or NPY), relative to the design file.",
              ""),
           _k("closed", "boolean", "For `points`/`file`: the curve is closed (a repeated last point is dropped). "
              "Built-in curves know whether they are closed.", False),
           _k("K", "integer", "Number of spline control points Q (eq. (4)); a polyline is resampled by arc length "
              "to K points.", 18, minimum=2,
              maximum=LIMITS["K"]),
           _k("M", "integer", "Number of directrix vertices (samples of the spline).", 199, minimum=3,
              maximum=LIMITS["M"]),
           _k("scale", "float", "Uniform factor applied to the curve.", 1.0, minimum=0.0, exclusive_minimum=True),
           _k("offset", "floats", "Translation [x, y, z] applied after scaling.", [0.0, 0.0, 0.0]),
       ]),
    _k("generatrix", "table", "The cross-section placed at the start of the directrix.", {}, children=[
        _k("kind", "choice", "`regular`: regular polygon; `polygon`: 2D points; `offsets`: 3D points "
           "(non-planar cross-section, Fig. 10); `line_network`: a graph of 2D `points` and `edges`, or the "
           "`preset` (Fig. 20), each edge sweeping one strip (stages see its vertices as an open polyline).", "regular",
           choices=("regular", "polygon", "offsets", "line_network")),
        _k("sides", "integer", "Number of sides of the regular polygon.", 3, minimum=2, maximum=LIMITS["sides"]),
        _k("circumradius", "float", "Circumradius of the regular polygon, in design units.", 0.3, minimum=0.0,
           exclusive_minimum=True),
        _k("phase", "float", "Rotation of the regular polygon in its plane, degrees.", 0.0),
        _k("points", "array", "Profile points: (N, 2) for `polygon`, (N, 3) for `offsets` (third coordinate "
           "along the tangent).", None),
        _k("edges", "array", "For `line_network`: pairs [i, j] of `points` indices, one strip each.", None),
        _k("preset", "choice", "For `line_network`: `hollow_beam` builds Fig. 20's double-layer beam from "
           "`sides`, `outer`, `inner` and `supports` instead of `points`/`edges`.", "", choices=("", "hollow_beam")),
        _k("outer", "float", "`hollow_beam`: outer circumradius.", 0.3, minimum=0.0, exclusive_minimum=True),
        _k("inner", "float", "`hollow_beam`: inner circumradius (less than `outer`).", 0.18, minimum=0.0,
           exclusive_minimum=True),
        _k("supports", "choice", "`hollow_beam`: `radial` joins corner k of both layers (3 strips per gluing "
           "curve); `zigzag` also joins inner k to outer k + 1 (4 strips).", "radial",
           choices=("radial", "zigzag")),
        _k("closed", "boolean", "Closed cross-section (N strips) or open (N - 1 strips).", True),
        _k("theta", "float", "Initial rotation about the first directrix edge, degrees.", 0.0),
        _k("scale", "float", "Initial scale of the profile.", 1.0, minimum=0.0, exclusive_minimum=True),
    ]),
    _k("tube", "table", "Initial construction planes and apex function.", {}, children=[
        _k("plane_normals", "choice", "`bisector`: bisecting planes, one normal per directrix vertex (an M-tube); "
           "`bisector_per_vertex`: the same, stored per gluing-curve vertex (M, N, 3) so each can be freed.",
           "bisector", choices=("bisector", "bisector_per_vertex")),
        _k("apex", "float", "Initial value of the apex-locating function a (1 = M-tube).", 1.0),
    ]),
    _k("symmetry", "table", "Symmetry enforced by change of variables (section 4.2); omit for none.", None,
       children=[
           _k("kind", "choice", "Rotational (n-fold about an axis) or mirror (about a plane).", REQUIRED,
              choices=("rotation", "mirror")),
           _k("order", "integer", "Order n of the rotation.", 2, minimum=2, maximum=LIMITS["K"]),
           _k("step", "integer", "Rotation: the index shift K/n of the control points goes with a turn of "
              "step * 360/n degrees (step coprime to n; 2 for a (2, 5) torus knot). 0 finds it from the initial "
              "curve; a curve that no step maps onto itself within 2 % of its bounding-box diagonal is refused.",
              0, minimum=0, maximum=LIMITS["K"]),
           _k("axis", "floats", "Rotation axis.", [0.0, 0.0, 1.0]),
           _k("center", "floats", "A point on the axis or the mirror plane.", [0.0, 0.0, 0.0]),
           _k("plane_normal", "floats", "Normal of the mirror plane.", [1.0, 0.0, 0.0]),
       ]),
    _k("units", "table", "Physical size of the built object (mapped onto `ctubes.fabrication.FabricationOptions`).",
       {}, children=[
           _k("length", "choice", "Drawing unit of every fabrication length and of the SVG, DXF and PDF files.",
              "mm", choices=("mm", "in")),
           _k("scale", "float", "Drawing units per design unit; 0 derives it from `target_length` or "
              "`tube_radius`. When all three are 0 the tube is built 100 mm across (the largest side of its "
              "bounding box).", 0.0, minimum=0.0),
           _k("target_length", "float", "Length of the built directrix, used when `scale` is 0 (at most 100 m).",
              0.0, minimum=0.0),
           _k("tube_radius", "float", "Mean cross-section circumradius once built, used when `scale` and "
              "`target_length` are 0.", 0.0, minimum=0.0),
       ]),
    _k("stages", "tables", "Optimization stages, run in order; each starts from the previous result. "
       "Omit to only construct the initial tube.", [], children=STAGE_KEYS),
    _k("fabrication", "table", "Flat strips for cutting. Every key but `enabled` is a field of "
       "`ctubes.fabrication.FabricationOptions`; lengths are in `units.length`.", {},
       children=[_k("enabled", "boolean", "Write the fabrication files at all.", True),
                 _k("min_strip_width", "float", "Narrowest strip (its shortest ruling, in `units.length`) that "
                    "is cut: a run whose built tube has a narrower one writes no strip files and ends with "
                    "status `too_small` (exit 3); `ctubes check` warns. 0 turns the check off.", 3.0,
                    minimum=0.0),
                 *_fabrication_keys()]),
    _k("folding", "table", "Rigid folding motion of a foldable M-tube (Fig. 19), traced after optimizing; "
       "omit for none. Writes `folding.gif` and `folding/frame_<k>.png`; result.json gets `folding`.", None,
       children=[
           _k("lobes", "integer", "Fold this many congruent lobes independently (M - 1 divisible by it).", 1,
              minimum=1, maximum=LIMITS["M"]),
           _k("steps", "integer", "Fold parameters from 1 (designed) to `end`.", 11, minimum=2,
              maximum=LIMITS["folding_steps"]),
           _k("end", "float", "Last fold parameter: the driving diagonal's length over its designed length "
              "(0: flat for a rhombic cross-section).", 0.0),
           _k("frames", "integer", "PNG frames of the first lobe's motion to write (evenly spaced, ends kept).",
              4, minimum=0, maximum=LIMITS["folding_frames"]),
           _k("gif", "boolean", "Write the animated `folding.gif` (first lobe, there and back).", True),
           _k("size", "integers", "Pixels [width, height] of the frames.", [320, 240],
              maximum=LIMITS["image_pixels"]),
       ]),
    _k("smooth", "table", "Also solve the smooth C-tube of the directrix spline (Appendix B, scipy `solve_ivp`): "
       "normal planes, the constant apex of `[tube].apex`, the design's first cross-section. Writes `smooth.obj`; "
       "result.json gets `smooth` "
       "with the discrete tube's `smooth_deviation` at `M` and `2 M - 1` vertices, the `observed_order` of "
       "convergence and, for a closed directrix, `open_end_gap` (the smooth M-tube's end mismatch, its "
       "holonomy). Omit for none.", None, children=[
           _k("rtol", "float", "Relative tolerance of the ODE solver.", 1e-9, minimum=0.0, exclusive_minimum=True),
           _k("atol", "float", "Absolute tolerance of the ODE solver.", 1e-11, minimum=0.0, exclusive_minimum=True),
           _k("samples", "integer", "Samples of the smooth gluing curves written to `smooth.obj`.", 400,
              minimum=2, maximum=LIMITS["smooth_samples"]),
           _k("M", "integer", "Directrix vertices of the discrete tube compared with the smooth one "
              "(0: `directrix.M`).", 0, minimum=0, maximum=LIMITS["M"]),
       ]),
    _k("cone_net", "table", "Make the tube a double cone-net (Appendix D): support strip i is a cone with apex "
       "`apices[i]` (a cylinder for a homogeneous [u, v, w, 0] point at infinity); the generatrix is placed on "
       "the axes at `lengths`. Replaces `[generatrix]` (but for `closed`) and `[tube].plane_normals` in every "
       "output; stages, if any, optimize the usual tube and the cone-net is built on their directrix and apex. "
       "result.json gets `cone_net.ruling_concurrency`.",
       None, children=[
           _k("apices", "array", "Apices V_i, (N, 3) points or (N, 4) homogeneous points.", REQUIRED),
           _k("lengths", "floats", "Signed distances of the first cross-section's vertices from X_0 along the "
              "axes towards V_i (non-zero).", REQUIRED),
       ]),
    _k("second_directrix", "table", "Also build the same C-tube from a second directrix through the same cone "
       "apices (Appendix C, Fig. 24): writes `supports_second.obj` (its node axes, a different torsion-free "
       "support structure); result.json gets `second_directrix`. Omit for none.", None, children=[
           _k("offset", "floats", "Start of the second directrix, X~_0 = X_0 + offset.", REQUIRED),
       ]),
    _k("state", "free-table", "Final variables of a previous run (written to `design.lock.toml`): "
       "`control_points`, `plane_normals`, `apex`, `theta`, `scale`. When present the tube starts from them.",
       None),
])



# -- tube networks (Fig. 21): a design with a top-level [network] table instead of [directrix] -------------------

NETWORK_VARIABLES = ("control_points", "plane_normals", "positions", "rotations")
#: Network terms and the weight each takes when a stage does not set it.
NETWORK_WEIGHTS = (
    ("target_fit", "Eq. (5): every tube's directrix to its initial curve.", 1.0),
    ("end_match", "End cross-section to the far arm's polygon (reversed traversal).", 100.0),
    ("gluing_edges", "Eq. (8): gluing edges no shorter than `l_min` (always on).", 1.0),
    ("normal_smoothness", "Eq. (10) on the plane normals; only counts when `plane_normals` is free.", 0.01),
    ("arm_tangency", "1 - cos of the angle between each tube's end edges and its arms.", 0.0),
)

NETWORK_STAGE_KEYS = (
    _k("name", "string", "Stage name, used in progress lines, checkpoints and the report (default `stage<k>`).",
       ""),
    _k("variables", "strings", "Variables the stage frees: any of control_points (interior spline points of every "
       "tube), plane_normals (interior plane normals; the end planes are the arms'), positions (connector "
       "centres), rotations (connector rotation vectors).", REQUIRED),
    _k("weights", "table", "Weight of each network term (each the mean over the tubes).", {},
       children=[_k(n, "float", doc, w, minimum=0.0) for n, doc, w in NETWORK_WEIGHTS]),
    _k("max_iterations", "integer", "L-BFGS iteration limit.", 1000, minimum=0, maximum=LIMITS["max_iterations"]),
    _k("gtol", "float", "Gradient tolerance (Table 1: 1e-5).", 1e-5, minimum=0.0, exclusive_minimum=True),
    _k("ftol", "float", "Relative objective-reduction tolerance (Table 1: 1e-10).", 1e-10, minimum=0.0,
       exclusive_minimum=True),
)

#: Arrays of a saved ``[network.state]`` and their shapes ("T" tubes, "C" connectors).
NETWORK_STATE = {"control_points": ("T", "K", 3), "plane_normals": ("T", "M", 3), "positions": ("C", 3),
                 "rotation_vectors": ("C", 3), "targets": ("T", "M", 3), "shifts": ("T",)}

NETWORK_SCHEMA = _k("network design file", "table", "", children=[
    _k("design", "table", "What the design is.", {}, children=DESIGN_KEYS),
    _k("network", "table", "A network of open C-tubes between rigid, identical connectors (Fig. 21).", REQUIRED,
       children=[
           _k("graph", "choice", "`square_antiprism`: 8 connectors on the antiprism's vertices, one tube per edge; "
              "`explicit`: the connectors and tubes of `[network.explicit]`.", "square_antiprism",
              choices=("square_antiprism", "explicit")),
           _k("radius", "float", "Antiprism: circumradius of its two squares, model units.", 1.0, minimum=0.0,
              exclusive_minimum=True),
           _k("unit_mm", "float", "Millimetres per model unit: the physical size of the design.", 250.0,
              minimum=0.0, exclusive_minimum=True),
           _k("K", "integer", "Spline control points per tube (the two end ones follow the arms).", 6, minimum=3,
              maximum=LIMITS["network_K"]),
           _k("M", "integer", "Directrix vertices per tube.", 15, minimum=3, maximum=LIMITS["network_M"]),
           _k("handle", "float", "Initial curves: Hermite tangent length / chord length.", 1.0, minimum=0.0,
              exclusive_minimum=True),
           _k("l_min", "float", "Eq. (8): shortest gluing edge.", 0.1, minimum=0.0),
           _k("connector", "table", "The one connector shape every node shares.", {}, children=[
               _k("sides", "integer", "Sides of the regular polygon at every arm end.", 4, minimum=3,
                  maximum=LIMITS["sides"]),
               _k("circumradius", "float", "Circumradius of that polygon.", 0.06, minimum=0.0,
                  exclusive_minimum=True),
               _k("phase_deg", "float", "Rotation of the polygon in the arm's (u, w) plane, degrees.", 45.0),
               _k("arm_length", "float", "Connector centre to arm end polygon.", 0.15, minimum=0.0,
                  exclusive_minimum=True),
               _k("arm_tilt_deg", "float", "Antiprism: arms tilted outward from the edge direction (curved "
                  "tubes), degrees.", 20.0),
               _k("arm_twist_deg", "float", "Antiprism: extra rotation of every end polygon about its arm, "
                  "degrees.", 10.0),
               _k("hub_fraction", "float", "Where along the arm (fraction of `arm_length`, in (0, 1)) the arm "
                  "meets the hub, for the mesh.", 0.45, minimum=0.0, exclusive_minimum=True),
           ]),
           _k("explicit", "table", "The graph when `graph = \"explicit\"` (required then, not allowed otherwise).",
              None, children=[
                  _k("positions", "array", "(C, 3) connector centres.", REQUIRED),
                  _k("rotations", "array", "(C, 3) rotation vectors of the connectors (default zeros).", None),
                  _k("arms", "array", "(A, 3) arm directions in the connector frame.", REQUIRED),
                  _k("ups", "array", "(A, 3) u axis of each arm polygon (default: a fixed frame).", None),
                  _k("tubes", "array", "(T, 4) rows [c0, a0, c1, a1]: a tube from arm a0 of connector c0 to arm "
                     "a1 of connector c1.", REQUIRED),
              ]),
           _k("stages", "tables", "Optimization stages, run in order, each from the previous result. Omit for "
              "the paper's two: `mtube` (control_points, positions) and `ctube` (plane_normals too).", None,
              children=NETWORK_STAGE_KEYS),
           _k("fabrication", "table", "Flat strips for cutting: any `ctubes.fabrication.FabricationOptions` field "
              "(`scale` defaults to `unit_mm`), plus `enabled`. Only the keys given are passed on.",
              {"enabled": True}, children=[_k("enabled", "boolean", "Write the fabrication files at all.", True),
                                           *_fabrication_keys(units=True)]),
           _k("state", "table", "Written by a run into `design.lock.toml`: the variables it reached. When present "
              "the stages start from it.", None,
              children=[_k(n, "array", "Shape (" + ", ".join(map(str, d)) + ("," if len(d) == 1 else "")
                           + "): T tubes, C connectors.", None) for n, d in NETWORK_STATE.items()]),
       ]),
])


def did_you_mean(word: str, options) -> str:
    """`` (did you mean 'x'?)`` for a close match among ``options``, else ``''``."""
    match = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


def _is_number(v) -> bool:
    """A finite int or float that a float holds (``10**400`` is not: float() would overflow)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    return abs(v) < 1e308 if isinstance(v, int) else math.isfinite(v)


def _describe(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_value(key: Key, value, path: str, problems: list) -> Any:
    """Return the normalized value, appending to ``problems`` when it is invalid."""
    kind = key.kind

    def bad(expect):
        problems.append((path, f"expected {expect}, got {_describe(value)}"))
        return None

    if kind == "string":
        if isinstance(value, str) and "\x00" in value:
            return bad("a string without NUL characters")
        return value if isinstance(value, str) else bad("a string")
    if kind == "boolean":
        return value if isinstance(value, bool) else bad("true or false")
    if kind == "choice":
        if value not in key.choices:
            problems.append((path, f"expected one of {', '.join(map(repr, key.choices))}, got {_describe(value)}"
                             + did_you_mean(value, key.choices)))
            return None
        return value
    if kind in ("integer", "float"):
        if kind == "integer" and (not isinstance(value, int) or isinstance(value, bool)):
            return bad("an integer")
        if kind == "float" and (not isinstance(value, int | float) or isinstance(value, bool)):
            return bad("a number")
        if not _is_number(value):
            return bad("a finite number" if kind == "float" else "an integer of at most " +
                       (f"{key.maximum:g}" if key.maximum is not None else "1e308"))
        if key.minimum is not None and (value < key.minimum or (key.exclusive_minimum and value == key.minimum)):
            op = ">" if key.exclusive_minimum else ">="
            problems.append((path, f"expected a value {op} {key.minimum:g}, got {_describe(value)}"))
            return None
        if key.maximum is not None and value > key.maximum:
            problems.append((path, f"expected a value <= {key.maximum:g}, got {_describe(value)}"))
            return None
        return float(value) if kind == "float" else value
    if kind == "float-or-list":
        if _is_number(value) or (isinstance(value, list) and all(_is_number(v) for v in value)):
            return value
        return bad("a finite number or a list of finite numbers")
    if kind in ("strings", "integers", "floats"):
        want = {"strings": (str,), "integers": (int,), "floats": (int, float)}[kind]
        if not isinstance(value, list) or not all(isinstance(v, want) and not isinstance(v, bool) for v in value):
            return bad(key.type_text().replace("list of", "a list of"))
        if kind == "floats" and not all(_is_number(v) for v in value):
            return bad("a list of finite numbers")
        if kind == "integers" and key.maximum is not None and not all(0 <= v <= key.maximum for v in value):
            return bad(f"a list of integers from 0 to {key.maximum:g}")
        if kind == "strings" and any("\x00" in v for v in value):
            return bad("strings without NUL characters")
        return [float(v) for v in value] if kind == "floats" else list(value)
    if kind == "array":
        if not isinstance(value, list) or not _numeric_nested(value):
            return bad("a (nested) list of finite numbers")
        return value
    if kind == "free-table":
        return dict(value) if isinstance(value, dict) else bad("a table")
    if kind == "table":
        if not isinstance(value, dict):
            return bad("a table")
        return _check_table(key.children, value, path, problems)
    if kind == "tables":
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            return bad("an array of tables ([[...]])")
        return [_check_table(key.children, v, f"{path}[{n}]", problems) for n, v in enumerate(value)]
    return value


def _numeric_nested(value, depth: int = 0) -> bool:
    if isinstance(value, list):
        return depth < 8 and all(_numeric_nested(v, depth + 1) for v in value)
    return _is_number(value)


def _check_table(children: tuple[Key, ...], table: dict, path: str, problems: list) -> dict:
    names = [c.name for c in children]
    out = {}
    for name in table:
        if name not in names:
            where = f"{path}.{name}" if path else name
            hint = did_you_mean(name, names)
            listing = ("see docs/design-files.md" if (hint and len(names) > 12)
                       else f"expected one of {', '.join(names)}")
            problems.append((where, f"unknown key{hint}; {listing}"))
    for child in children:
        where = f"{path}.{child.name}" if path else child.name
        if child.name in table:
            out[child.name] = _check_value(child, table[child.name], where, problems)
        elif child.required:
            problems.append((where, f"missing required key ({child.type_text()}: {child.doc})"))
        elif child.kind == "table" and child.default is not None:
            out[child.name] = _check_table(child.children, {}, where, problems)
        else:
            out[child.name] = _copy(child.default)
    return out


def _copy(v):
    if isinstance(v, list):
        return [_copy(x) for x in v]
    if isinstance(v, dict):
        return {k: _copy(x) for k, x in v.items()}
    return v


def validate(doc: dict, source: str = "<design>", schema: Key = SCHEMA) -> dict:
    """Check a parsed design against :data:`SCHEMA` (or ``schema``, e.g. :data:`NETWORK_SCHEMA`); fill defaults.

    Only structure, types and ranges are checked here; cross-key rules (one of
    ``curve``/``points``/``file``, term arguments) are in :mod:`ctubes.design.load`.

    Raises
    ------
    DesignError
        Naming ``source``, every offending key path and what was expected.
    """
    problems: list[tuple[str, str]] = []
    if not isinstance(doc, dict):
        raise DesignError(source, [("", "expected a TOML table at the top level")])
    out = _check_table(schema.children, doc, "", problems)
    if problems:
        raise DesignError(source, problems)
    return out


def walk(key: Key = SCHEMA, prefix: str = ""):
    """Yield ``(path, key)`` for every key of the schema, depth first, in declaration order."""
    for child in key.children:
        path = f"{prefix}.{child.name}" if prefix else child.name
        yield path, child
        if child.kind in ("table", "tables"):
            yield from walk(child, path + ("[]" if child.kind == "tables" else ""))
