"""Network design files: the TOML loader of :class:`ctubes.network.spec.NetworkSpec` and the Fig. 21 example.

A network design file has a ``[design]`` header (``name``, ``title``, ``figure``, as the
other gallery files) and a top-level ``[network]`` table::

    [network]
    graph = "square_antiprism"  # or "explicit", with [network.explicit]
    unit_mm = 250.0
    K = 6
    M = 15

    [network.connector]
    sides = 4
    circumradius = 0.06
    arm_tilt_deg = 20.0

    [[network.stages]]
    name = "mtube"
    variables = ["control_points", "positions"]
    [network.stages.weights]
    end_match = 100.0
    arm_tangency = 10.0

    [network.fabrication]
    joining = "tabs"

Every key is described by :data:`ctubes.design.schema.NETWORK_SCHEMA`, the schema engine of every design file:
unknown keys, wrong types and out-of-range values are errors, reported with their key path
(``network.connector.sides``); so are the cross-key rules checked here (graph, shapes, fabrication).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ctubes.core.generatrix import regular_polygon
from ctubes.design.load import parse_toml, read_text_file
from ctubes.design.schema import NETWORK_SCHEMA, NETWORK_STATE, NETWORK_VARIABLES, validate
from ctubes.errors import CTubeError, DesignError
from ctubes.network.connectors import Connector, rotation_matrix
from ctubes.network.spec import NetworkSpec, network_stage, square_antiprism, transitive_network

__all__ = ["FIG21_PATH", "fig21_spec", "is_network_design", "load_network_design"]


def _fig21_stages() -> list:
    return [
        network_stage("mtube", ["control_points", "positions"],
                      {"target_fit": 1.0, "end_match": 100.0, "gluing_edges": 1.0, "arm_tangency": 10.0}, 1000),
        network_stage("ctube", ["control_points", "plane_normals", "positions"],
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

    For the CLI: such files go to :func:`load_network_design` and the network kind of :mod:`ctubes.runs.pipeline`,
    the others to :func:`ctubes.design.load_design`.

    >>> is_network_design("fig21-network"), is_network_design({"directrix": {"curve": "trefoil"}})
    (True, False)
    """
    if isinstance(source, dict):
        return isinstance(source.get("network"), dict)
    path = _resolve(source)
    if "\x00" in str(source) or not path.is_file():  # not a readable file: the tube loader says why
        return False
    try:
        doc = parse_toml(read_text_file(path, str(source)), str(source))
    except DesignError:
        return False  # the tube loader reads it again and reports what is wrong
    return isinstance(doc.get("network"), dict)


def _read(source, overrides) -> tuple[str, dict]:
    """``(label, document)`` of a path, a gallery name or a parsed dict, with the overrides applied."""
    label = "network"
    if isinstance(source, str | Path):
        label = str(source)
        doc = parse_toml(read_text_file(_resolve(source), label), label)
    elif isinstance(source, dict):
        doc = source
    else:
        raise DesignError(label, [("", f"expected a path or a dict, received {type(source).__name__}")])
    if overrides:
        from ctubes.design.load import apply_overrides

        doc = apply_overrides(doc, overrides, label)
    if "network" not in doc and "design" not in doc:  # the [network] table itself
        doc = {"network": doc}
    if not isinstance(doc.get("network"), dict):
        raise DesignError(label, [("network", "required: a [network] table")])
    return label, doc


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
        Every problem found, each with its key path (``network.connector.sides``): first those of
        :data:`ctubes.design.schema.NETWORK_SCHEMA` (types, ranges, unknown keys), then the cross-key rules.

    Examples
    --------
    >>> spec = load_network_design({"network": {"graph": "square_antiprism", "K": 5}})
    >>> spec.K, spec.num_tubes
    (5, 16)
    >>> load_network_design({"network": {"K": "six"}})
    Traceback (most recent call last):
    ...
    ctubes.errors.DesignError: network: network.K: expected an integer, got 'six'
    """
    label, doc = _read(source, overrides)
    valid = validate(doc, label, NETWORK_SCHEMA)
    header, net = valid["design"], valid["network"]
    problems: list[tuple[str, str]] = []
    connector, positions, rotations, tubes = _graph(net, problems)
    stages = _stages(net["stages"], problems)
    fabrication = _fabrication(net, doc["network"].get("fabrication"), problems)
    state = _state(net, tubes, positions, problems)
    if problems:
        raise DesignError(label, problems)
    return NetworkSpec(name=header["name"] or (Path(label).stem if label != "network" else "network"),
                       connector=connector, positions=positions, rotations=rotations, tubes=tubes, K=net["K"],
                       M=net["M"], unit_mm=net["unit_mm"], handle=net["handle"], l_min=net["l_min"], stages=stages,
                       fabrication=fabrication, title=header["title"], figure=header["figure"], state=state,
                       doc=doc)


def _graph(net: dict, problems: list) -> tuple:
    """``(connector, positions (C, 3), rotations (C, 3, 3), tubes (T, 4))``, or Nones when a problem was found."""
    none = (None, None, None, None)
    con = net["connector"]
    if con["hub_fraction"] >= 1:
        problems.append(("network.connector.hub_fraction",
                         f"expected a number in (0, 1), received {con['hub_fraction']!r}"))
    profile = regular_polygon(con["sides"], con["circumradius"], np.radians(con["phase_deg"]))
    if net["graph"] == "explicit":
        return _explicit(net["explicit"], con, profile, problems)
    if net["explicit"] is not None:
        problems.append(("network.explicit", "only used with graph = \"explicit\""))
    if problems:
        return none
    positions, edges, rotations = square_antiprism(net["radius"])
    connector, tubes = transitive_network(positions, edges, rotations, profile=profile, arm_length=con["arm_length"],
                                          tilt_deg=con["arm_tilt_deg"], twist_deg=con["arm_twist_deg"])
    return connector, positions, rotations, tubes


def _rows(table: dict, key: str, what: str, cols: int, problems: list, default=None, dtype=float):
    """``table[key]`` (or ``default``) as an ``(n, cols)`` array with ``n >= 1``, else None and a problem."""
    value = table[key] if table[key] is not None else default
    path = f"network.explicit.{key}"
    try:
        a = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        problems.append((path, f"expected {what}, received {value!r}"))
        return None
    if a.ndim != 2 or a.shape[1] != cols or a.shape[0] < 1 or (dtype is float and not np.isfinite(a).all()):
        problems.append((path, f"expected {what} of finite numbers, received shape {a.shape}"))
        return None
    return a


def _explicit(ex, con: dict, profile, problems: list) -> tuple:
    """The graph of ``[network.explicit]``."""
    none = (None, None, None, None)
    if ex is None:
        problems.append(("network.explicit", "required with graph = \"explicit\": a table"))
        return none
    positions = _rows(ex, "positions", "(C, 3) connector centres", 3, problems)
    arms = _rows(ex, "arms", "(A, 3) arm directions", 3, problems)
    tubes = _rows(ex, "tubes", "(T, 4) rows [c0, a0, c1, a1]", 4, problems, dtype=int)
    rv = ups = None
    if positions is not None:
        rv = _rows(ex, "rotations", "(C, 3) rotation vectors", 3, problems, default=np.zeros_like(positions).tolist())
        if rv is not None and rv.shape != positions.shape:
            problems.append(("network.explicit.rotations", f"expected shape {positions.shape}, received {rv.shape}"))
    if arms is not None:
        default_up = [[0.0, 0.0, 1.0] if abs(a[2]) < 0.9 * np.linalg.norm(a) else [1.0, 0.0, 0.0]
                      for a in arms.tolist()]
        ups = _rows(ex, "ups", "(A, 3) arm polygon u axes", 3, problems, default=default_up)
        if ups is not None and ups.shape != arms.shape:
            problems.append(("network.explicit.ups", f"expected shape {arms.shape}, received {ups.shape}"))
    if problems:
        return none
    try:
        connector = Connector.from_profile(arms, ups, con["arm_length"], profile, con["hub_fraction"])
    except ValueError as exc:
        problems.append(("network.explicit.arms", str(exc)))
        return none
    return connector, positions, np.asarray([rotation_matrix(w) for w in rv]), tubes


def _stages(raw, problems: list) -> list:
    """The network :class:`ctubes.optimize.Stage` list of ``[[network.stages]]`` (the paper's two when absent)."""
    if raw is None:
        return _fig21_stages()
    if not raw:
        problems.append(("network.stages", "expected a non-empty array of tables [[network.stages]]"))
        return []
    stages = []
    for k, st in enumerate(raw):
        where = f"network.stages[{k}]"
        variables = st["variables"]
        if not variables or any(v not in NETWORK_VARIABLES for v in variables):
            problems.append((f"{where}.variables", f"expected a non-empty subset of {list(NETWORK_VARIABLES)}, "
                             f"received {variables!r}"))
            continue
        try:
            stages.append(network_stage(st["name"] or f"stage{k}", variables, st["weights"], st["max_iterations"],
                                        st["gtol"], st["ftol"]))
        except CTubeError as exc:
            problems.append((where, str(exc)))
    return stages


def _fabrication(net: dict, given, problems: list) -> dict | None:
    """The ``FabricationOptions`` fields the design sets (None: fabrication disabled); checked by building them."""
    fab = net["fabrication"]
    options = {k: fab[k] for k in (given or {}) if k != "enabled"}
    if options:
        from ctubes.fabrication import FabricationOptions

        try:
            FabricationOptions.from_dict({**options, "scale": options.get("scale", net["unit_mm"])})
        except ValueError as exc:
            problems.append(("network.fabrication", str(exc)))
    return options if fab["enabled"] else None


def _state(net: dict, tubes, positions, problems: list) -> dict | None:
    """Check a ``[network.state]`` table against the network's sizes; the arrays as lists, or None."""
    table = net["state"]
    if table is None or tubes is None or positions is None:
        return None
    sizes = {"T": len(tubes), "C": len(positions), "K": net["K"], "M": net["M"]}
    out = {}
    for key, dims in NETWORK_STATE.items():
        if table[key] is None:
            if key != "plane_normals":  # absent: bisecting planes
                problems.append((f"network.state.{key}", "missing"))
            continue
        expected = tuple(sizes.get(d, d) for d in dims)
        try:
            a = np.asarray(table[key], dtype=float)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != expected or not np.all(np.isfinite(a)):
            got = "not a numeric array" if a is None else f"shape {a.shape}"
            problems.append((f"network.state.{key}", f"expected finite numbers of shape {expected}, received {got}"))
            continue
        out[key] = a.astype(int).tolist() if key == "shifts" else a.tolist()
    return out
