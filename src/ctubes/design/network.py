"""Network design files: the TOML loader of :class:`ctubes.network.spec.NetworkSpec` and the Fig. 21 example.

A network design file has a ``[design]`` header (``name``, ``title``, ``figure``, as the
other gallery files) and a top-level ``[network]`` table::

    [network]
    graph = "square_antiprism"  # or "explicit" (then [network.explicit] is required)
    radius = 1.0                # antiprism: circumradius of its two squares, model units
    unit_mm = 250.0             # millimetres per model unit: the physical size of the design
    K = 6                       # spline control points per tube (the two end ones follow the arms)
    M = 15                      # directrix vertices per tube
    handle = 1.0                # initial curves: Hermite tangent length / chord length
    l_min = 0.1                 # eq. (8)

    [network.connector]         # one connector shape shared by every node
    sides = 4                   # regular polygon at every arm end
    circumradius = 0.06
    phase_deg = 45.0            # rotation of the polygon in the arm's (u, w) plane
    arm_length = 0.15           # connector centre to arm end polygon
    arm_tilt_deg = 20.0         # antiprism: arms tilted outward from the edge direction (curved tubes)
    arm_twist_deg = 10.0        # antiprism: extra rotation of every end polygon about its arm

    [network.explicit]          # graph = "explicit" only
    positions = [[x, y, z], ...]        # (C, 3) connector centres
    rotations = [[wx, wy, wz], ...]     # (C, 3) rotation vectors of the connectors (default zeros)
    arms = [[dx, dy, dz], ...]          # (A, 3) arm directions in the connector frame
    ups = [[ux, uy, uz], ...]           # (A, 3) u axis of each arm polygon (default: a fixed frame)
    tubes = [[c0, a0, c1, a1], ...]     # tube from arm a0 of connector c0 to arm a1 of connector c1

    [[network.stages]]          # run in order, each from the previous result
    name = "mtube"
    variables = ["control_points", "positions"]  # also "plane_normals", "rotations"
    max_iterations = 1000
    gtol = 1e-5
    ftol = 1e-10
    [network.stages.weights]    # target_fit (eq. 5), end_match, gluing_edges (eq. 8),
                                # normal_smoothness (eq. 10), arm_tangency
    target_fit = 1.0
    end_match = 100.0

    [network.fabrication]       # any ctubes.fabrication.FabricationOptions field, plus enabled
    enabled = true
    joining = "tabs"

    [network.state]             # written by a run into design.lock.toml: the variables it reached
    control_points = [...]      # (T, K, 3); also plane_normals (T, M, 3), positions (C, 3),
                                # rotation_vectors (C, 3), targets (T, M, 3), shifts (T,)

Unknown keys are errors, reported with their key path (``network.connector.sides``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from ctubes.core.generatrix import regular_polygon
from ctubes.errors import DesignError
from ctubes.network.connectors import Connector, rotation_matrix
from ctubes.network.spec import VARIABLES, WEIGHTS, NetworkSpec, NetworkStage, square_antiprism, transitive_network

__all__ = ["fig21_spec", "is_network_design", "load_network_design"]


def _fig21_stages() -> list:
    return [
        NetworkStage("mtube", ["control_points", "positions"],
                     {"target_fit": 1.0, "end_match": 100.0, "gluing_edges": 1.0, "arm_tangency": 10.0}, 1000),
        NetworkStage("ctube", ["control_points", "plane_normals", "positions"],
                     {"target_fit": 1.0, "end_match": 100.0, "gluing_edges": 1.0, "normal_smoothness": 0.001,
                      "arm_tangency": 10.0}, 5000),
    ]


def fig21_spec() -> NetworkSpec:
    """The Fig. 21 network (``examples/fig21-network.toml``): 8 identical 4-arm connectors, 16 tubes, K = 6, M = 15.

    Examples
    --------
    >>> spec = fig21_spec()
    >>> spec.num_connectors, spec.num_tubes, spec.connector.num_arms, (spec.K, spec.M)
    (8, 16, 4, (6, 15))
    """
    return load_network_design(FIG21_PATH)


FIG21_PATH = Path(__file__).resolve().parent.parent / "examples" / "fig21-network.toml"
if not FIG21_PATH.is_file():  # until the CLI dispatches network designs, the file may live beside this module
    FIG21_PATH = Path(__file__).resolve().parent / "fig21-network.toml"


# -- loading ----------------------------------------------------------------------------------------------------

_TOP = {"graph", "radius", "unit_mm", "K", "M", "handle", "l_min", "connector", "explicit", "stages", "fabrication",
        "state"}
#: Arrays of a saved ``[network.state]`` (a run's ``design.lock.toml``) and their shapes ("T" tubes, "C" connectors).
_STATE = {"control_points": ("T", "K", 3), "plane_normals": ("T", "M", 3), "positions": ("C", 3),
          "rotation_vectors": ("C", 3), "targets": ("T", "M", 3), "shifts": ("T",)}
_CONNECTOR = {"sides", "circumradius", "phase_deg", "arm_length", "arm_tilt_deg", "arm_twist_deg", "hub_fraction"}
_EXPLICIT = {"positions", "rotations", "arms", "ups", "tubes"}
_STAGE = {"name", "variables", "weights", "max_iterations", "gtol", "ftol"}


class _Reader:
    def __init__(self, source: str):
        self.source = source
        self.problems: list[tuple[str, str]] = []

    def unknown(self, table: dict, allowed: set, path: str):
        for k in table:
            if k not in allowed:
                self.problems.append((f"{path}.{k}" if path else k, f"unknown key; expected one of {sorted(allowed)}"))

    def num(self, table, key, path, default, *, positive=False, minimum=None, integer=False):
        v = table.get(key, default)
        full = f"{path}.{key}"
        ok = isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v)
        if integer:
            ok = ok and isinstance(v, int)
        if ok and positive and not v > 0:
            ok = False
        if ok and minimum is not None and v < minimum:
            ok = False
        if not ok:
            what = "an integer" if integer else "a number"
            if positive:
                what += " > 0"
            if minimum is not None:
                what += f" >= {minimum}"
            self.problems.append((full, f"expected {what}, received {v!r}"))
            return default
        return v

    def array(self, table, key, path, shape_doc, cols, default=None, dtype=float):
        v = table.get(key, default)
        full = f"{path}.{key}"
        if v is None:
            self.problems.append((full, f"required: {shape_doc}"))
            return None
        try:
            a = np.asarray(v, dtype=dtype)
        except (TypeError, ValueError):
            self.problems.append((full, f"expected {shape_doc}, received {v!r}"))
            return None
        if a.ndim != 2 or a.shape[1] != cols or a.shape[0] < 1 or (dtype is float and not np.isfinite(a).all()):
            self.problems.append((full, f"expected {shape_doc} of finite numbers, received shape {a.shape}"))
            return None
        return a


def _resolve(source) -> Path:
    """A path, or a gallery name (``fig21-network``) of a file in ``ctubes/examples`` (or beside this module)."""
    path = Path(source)
    if path.is_file() or path.suffix == ".toml":
        return path
    for folder in (Path(__file__).resolve().parent.parent / "examples", Path(__file__).resolve().parent):
        if (folder / f"{source}.toml").is_file():
            return folder / f"{source}.toml"
    return path


def is_network_design(source) -> bool:
    """True when ``source`` (path, gallery name or parsed dict) is a network design: it has a ``[network]`` table.

    For the CLI: such files go to :func:`load_network_design` and :func:`ctubes.network.run_network`,
    the others to :func:`ctubes.design.load_design`.

    >>> is_network_design("fig21-network"), is_network_design({"directrix": {"curve": "trefoil"}})
    (True, False)
    """
    if isinstance(source, dict):
        return isinstance(source.get("network"), dict)
    try:
        doc = tomllib.loads(_resolve(source).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError):
        return False
    return isinstance(doc.get("network"), dict)


def load_network_design(source, overrides=None) -> NetworkSpec:
    """Read and validate a network design: a TOML file path, a TOML text's parsed dict, or the ``[network]`` dict.

    Parameters
    ----------
    source : str, Path or dict
        A path to a ``.toml`` file, a gallery name (``"fig21-network"``), a parsed document
        (with a ``network`` table) or the ``network`` table itself.

    overrides : list of str, optional
        ``KEY.PATH=VALUE`` changes applied before validation, as ``ctubes run --set``
        (``network.stages.0.max_iterations=50``).

    Returns
    -------
    NetworkSpec

    Raises
    ------
    ctubes.design.DesignError
        Every problem found, each with its key path (``network.connector.sides``).

    Examples
    --------
    >>> spec = load_network_design({"network": {"graph": "square_antiprism", "K": 5}})
    >>> spec.K, spec.num_tubes
    (5, 16)
    >>> load_network_design({"network": {"K": "six"}})
    Traceback (most recent call last):
    ...
    ctubes.errors.DesignError: network: network.K: expected an integer >= 3, received 'six'
    """
    label = "network"
    if isinstance(source, str | Path):
        path = _resolve(source)
        label = str(source)
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise DesignError(label, [("", f"could not be read ({exc})")]) from None
        except tomllib.TOMLDecodeError as exc:
            raise DesignError(label, [("", f"not valid TOML: {exc}")]) from None
    elif isinstance(source, dict):
        doc = source
    else:
        raise DesignError(label, [("", f"expected a path or a dict, received {type(source).__name__}")])
    if overrides:
        from ctubes.design.load import apply_overrides

        doc = apply_overrides(doc, overrides, label)
    header = doc.get("design", {}) if isinstance(doc.get("design", {}), dict) else {}
    net = doc["network"] if "network" in doc else (doc if "design" not in doc else None)
    if not isinstance(net, dict):
        raise DesignError(label, [("network", "required: a [network] table")])
    r = _Reader(label)
    r.unknown(net, _TOP, "network")
    name = str(header.get("name", Path(label).stem if label != "network" else "network"))
    graph = net.get("graph", "square_antiprism")
    K = r.num(net, "K", "network", 6, integer=True, minimum=3)
    M = r.num(net, "M", "network", 15, integer=True, minimum=3)
    unit_mm = r.num(net, "unit_mm", "network", 250.0, positive=True)
    handle = r.num(net, "handle", "network", 1.0, positive=True)
    l_min = r.num(net, "l_min", "network", 0.1, minimum=0.0)
    con = net.get("connector", {})
    if not isinstance(con, dict):
        r.problems.append(("network.connector", "expected a table"))
        con = {}
    r.unknown(con, _CONNECTOR, "network.connector")
    sides = r.num(con, "sides", "network.connector", 4, integer=True, minimum=3)
    circ = r.num(con, "circumradius", "network.connector", 0.06, positive=True)
    phase = r.num(con, "phase_deg", "network.connector", 45.0)
    arm_length = r.num(con, "arm_length", "network.connector", 0.15, positive=True)
    tilt = r.num(con, "arm_tilt_deg", "network.connector", 20.0)
    twist = r.num(con, "arm_twist_deg", "network.connector", 10.0)
    hub = r.num(con, "hub_fraction", "network.connector", 0.45, positive=True)
    if isinstance(hub, float | int) and hub >= 1:
        r.problems.append(("network.connector.hub_fraction", f"expected a number in (0, 1), received {hub!r}"))
    profile = regular_polygon(int(sides), float(circ), np.radians(phase)) if not r.problems else None
    connector = positions = rotations = tubes = None
    if graph == "square_antiprism":
        radius = r.num(net, "radius", "network", 1.0, positive=True)
        if "explicit" in net:
            r.problems.append(("network.explicit", "only used with graph = \"explicit\""))
        if profile is not None and not r.problems:
            positions, edges, rotations = square_antiprism(float(radius))
            connector, tubes = transitive_network(positions, edges, rotations, profile=profile,
                                                  arm_length=float(arm_length), tilt_deg=float(tilt),
                                                  twist_deg=float(twist))
    elif graph == "explicit":
        ex = net.get("explicit")
        if not isinstance(ex, dict):
            r.problems.append(("network.explicit", "required with graph = \"explicit\": a table"))
            ex = {}
        r.unknown(ex, _EXPLICIT, "network.explicit")
        positions = r.array(ex, "positions", "network.explicit", "(C, 3) connector centres", 3)
        arms = r.array(ex, "arms", "network.explicit", "(A, 3) arm directions", 3)
        tubes = r.array(ex, "tubes", "network.explicit", "(T, 4) rows [c0, a0, c1, a1]", 4, dtype=int)
        rv = None
        if positions is not None:
            rv = r.array(ex, "rotations", "network.explicit", "(C, 3) rotation vectors", 3,
                         default=np.zeros_like(positions).tolist())
            if rv is not None and rv.shape != positions.shape:
                r.problems.append(("network.explicit.rotations", f"expected shape {positions.shape}, received "
                                   f"{rv.shape}"))
        ups = None
        if arms is not None:
            default_up = [[0.0, 0.0, 1.0] if abs(a[2]) < 0.9 * np.linalg.norm(a) else [1.0, 0.0, 0.0]
                          for a in arms.tolist()]
            ups = r.array(ex, "ups", "network.explicit", "(A, 3) arm polygon u axes", 3, default=default_up)
            if ups is not None and ups.shape != arms.shape:
                r.problems.append(("network.explicit.ups", f"expected shape {arms.shape}, received {ups.shape}"))
        if not r.problems and profile is not None:
            try:
                connector = Connector.from_profile(arms, ups, float(arm_length), profile, float(hub))
            except ValueError as exc:
                r.problems.append(("network.explicit.arms", str(exc)))
            rotations = np.asarray([rotation_matrix(w) for w in rv])
    else:
        r.problems.append(("network.graph", f"expected \"square_antiprism\" or \"explicit\", received {graph!r}"))
    stages = []
    raw_stages = net.get("stages", None)
    if raw_stages is None:
        stages = _fig21_stages()
    elif not isinstance(raw_stages, list) or not raw_stages:
        r.problems.append(("network.stages", "expected a non-empty array of tables [[network.stages]]"))
    else:
        for k, st in enumerate(raw_stages):
            p = f"network.stages[{k}]"
            if not isinstance(st, dict):
                r.problems.append((p, "expected a table"))
                continue
            r.unknown(st, _STAGE, p)
            variables = st.get("variables")
            if not (isinstance(variables, list) and variables and all(v in VARIABLES for v in variables)):
                r.problems.append((f"{p}.variables", f"expected a non-empty subset of {list(VARIABLES)}, received "
                                   f"{variables!r}"))
                variables = ["control_points"]
            weights = st.get("weights", {})
            if not isinstance(weights, dict):
                r.problems.append((f"{p}.weights", "expected a table of term = weight"))
                weights = {}
            for wk, wv in weights.items():
                if wk not in WEIGHTS:
                    r.problems.append((f"{p}.weights.{wk}", f"unknown term; expected one of {list(WEIGHTS)}"))
                elif not (isinstance(wv, int | float) and not isinstance(wv, bool) and np.isfinite(wv) and wv >= 0):
                    r.problems.append((f"{p}.weights.{wk}", f"expected a number >= 0, received {wv!r}"))
            weights = {k2: v2 for k2, v2 in weights.items() if k2 in WEIGHTS}
            stages.append(NetworkStage(str(st.get("name", f"stage{k}")), list(variables), dict(weights),
                                       int(r.num(st, "max_iterations", p, 1000, integer=True, minimum=0)),
                                       float(r.num(st, "gtol", p, 1e-5, positive=True)),
                                       float(r.num(st, "ftol", p, 1e-10, positive=True))))
    fab = net.get("fabrication", {"enabled": True})
    if not isinstance(fab, dict):
        r.problems.append(("network.fabrication", "expected a table"))
        fab = {}
    fab = dict(fab)
    enabled = fab.pop("enabled", True)
    if fab:
        from ctubes.fabrication import FabricationOptions

        unknown = set(fab) - set(FabricationOptions.FIELDS or {})
        for k in sorted(unknown):
            r.problems.append((f"network.fabrication.{k}", "unknown fabrication option"))
        if not unknown:
            try:
                FabricationOptions.from_dict({**fab, "scale": fab.get("scale", unit_mm)})
            except ValueError as exc:
                r.problems.append(("network.fabrication", str(exc)))
    state = None
    if tubes is not None and positions is not None and isinstance(K, int) and isinstance(M, int):
        state = _read_state(r, net.get("state"), T=len(tubes), C=len(positions), K=K, M=M)
    if r.problems:
        raise DesignError(label, r.problems)
    return NetworkSpec(name=name, connector=connector, positions=positions, rotations=rotations, tubes=tubes,
                       K=int(K), M=int(M), unit_mm=float(unit_mm), handle=float(handle), l_min=float(l_min),
                       stages=stages, fabrication=fab if enabled else None, title=str(header.get("title", "")),
                       figure=str(header.get("figure", "")), state=state,
                       doc=doc if "network" in doc else {"network": doc})


def _read_state(r: _Reader, table, *, T: int, C: int, K: int, M: int) -> dict | None:
    """Check a ``[network.state]`` table against the network's sizes; the arrays as lists, or None."""
    if table is None:
        return None
    if not isinstance(table, dict):
        r.problems.append(("network.state", "expected a table (a run's saved variables)"))
        return None
    r.unknown(table, set(_STATE), "network.state")
    sizes = {"T": T, "C": C, "K": K, "M": M}
    out = {}
    for key, dims in _STATE.items():
        if key not in table:
            if key != "plane_normals":  # absent: bisecting planes
                r.problems.append((f"network.state.{key}", "missing"))
            continue
        expected = tuple(sizes.get(d, d) for d in dims)
        try:
            a = np.asarray(table[key], dtype=float)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != expected or not np.all(np.isfinite(a)):
            got = "not a numeric array" if a is None else f"shape {a.shape}"
            r.problems.append((f"network.state.{key}", f"expected finite numbers of shape {expected}, received {got}"))
            continue
        out[key] = a.astype(int).tolist() if key == "shifts" else a.tolist()
    return out
