"""Network designs: :class:`NetworkSpec`, the Fig. 21 gallery builder and the TOML loader.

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
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..design.schema import DesignError
from ..generatrix import regular_polygon
from .connectors import Connector, rotation_matrix

VARIABLES = ("control_points", "plane_normals", "positions", "rotations")
WEIGHTS = ("target_fit", "end_match", "gluing_edges", "normal_smoothness", "arm_tangency")


@dataclass
class NetworkStage:
    """One optimization stage of a network.

    Attributes
    ----------
    name : str
    variables : list of str
        Subset of ``control_points`` (interior spline points of every tube), ``plane_normals``
        (interior plane normals; the end planes are the arms'), ``positions`` (connector
        centres ``Y``) and ``rotations`` (connector rotation vectors).
    weights : dict
        ``target_fit`` (eq. 5), ``end_match`` (end cross-section to arm polygon),
        ``gluing_edges`` (eq. 8, always on) and ``normal_smoothness`` (eq. 10, used when
        plane normals are free) and ``arm_tangency`` (end edges along the arms, default 0).
    max_iterations : int
    gtol, ftol : float
        L-BFGS-B stopping rules, as in Table 1.
    """

    name: str
    variables: list
    weights: dict = field(default_factory=dict)
    max_iterations: int = 1000
    gtol: float = 1e-5
    ftol: float = 1e-10

    def resolved_weights(self) -> dict:
        w = {"target_fit": 1.0, "end_match": 100.0, "gluing_edges": 1.0, "normal_smoothness": 0.01,
             "arm_tangency": 0.0}
        w.update({k: float(v) for k, v in self.weights.items()})
        if "plane_normals" not in self.variables:
            w["normal_smoothness"] = 0.0
        return w

    def to_dict(self) -> dict:
        return {"name": self.name, "variables": list(self.variables), "weights": dict(self.weights),
                "max_iterations": int(self.max_iterations), "gtol": self.gtol, "ftol": self.ftol}


@dataclass
class NetworkSpec:
    """A network of open C-tubes between rigid, identical connectors.

    Attributes
    ----------
    name, title, figure : str
    connector : Connector
        Shared shape (local frame).
    positions : (C, 3) float array
        Initial connector centres ``Y``.
    rotations : (C, 3, 3) float array
        Initial connector orientations.
    tubes : (T, 4) int array
        Rows ``(c0, a0, c1, a1)``: tube from arm ``a0`` of connector ``c0`` to arm ``a1`` of ``c1``.
    K, M : int
        Spline control points and directrix vertices per tube.
    unit_mm : float
        Millimetres per model unit.
    handle : float
        Initial Hermite tangent length relative to the chord.
    l_min : float
        Eq. (8).
    stages : list of NetworkStage
    fabrication : dict or None
        FabricationOptions fields (``scale`` defaults to ``unit_mm``); None: no fabrication files.
    state : dict or None
        A saved :class:`ctubes.network.problem.NetworkState` (``to_dict()``) to start from: the
        ``[network.state]`` of a run's ``design.lock.toml``. None: the initial curves.
    doc : dict or None
        The document as read (after ``--set`` overrides), for writing the lock file.
    """

    name: str
    connector: Connector
    positions: np.ndarray
    rotations: np.ndarray
    tubes: np.ndarray
    K: int = 6
    M: int = 15
    unit_mm: float = 1.0
    handle: float = 1.0
    l_min: float = 0.1
    stages: list = field(default_factory=list)
    fabrication: dict | None = None
    title: str = ""
    figure: str = ""
    state: dict | None = None
    doc: dict | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        self.positions = np.asarray(self.positions, dtype=float)
        self.rotations = np.asarray(self.rotations, dtype=float)
        self.tubes = np.asarray(self.tubes, dtype=int)
        C, A = self.positions.shape[0], self.connector.num_arms
        problems = []
        if self.positions.ndim != 2 or self.positions.shape[1] != 3:
            problems.append(("network.positions", f"expected shape (C, 3), received {self.positions.shape}"))
        if self.rotations.shape != (C, 3, 3):
            problems.append(("network.rotations", f"expected shape ({C}, 3, 3), received {self.rotations.shape}"))
        if self.tubes.ndim != 2 or self.tubes.shape[1] != 4 or self.tubes.shape[0] < 1:
            problems.append(("network.tubes", f"expected rows (c0, a0, c1, a1), received shape {self.tubes.shape}"))
        else:
            bad_c = (self.tubes[:, [0, 2]] < 0) | (self.tubes[:, [0, 2]] >= C)
            bad_a = (self.tubes[:, [1, 3]] < 0) | (self.tubes[:, [1, 3]] >= A)
            if bad_c.any() or bad_a.any():
                problems.append(("network.tubes", f"connector indices must lie in [0, {C}) and arm indices in "
                                 f"[0, {A}); received {self.tubes.tolist()}"))
            ends = [tuple(r) for r in self.tubes[:, :2].tolist()] + [tuple(r) for r in self.tubes[:, 2:].tolist()]
            dup = sorted({e for e in ends if ends.count(e) > 1})
            if dup:
                problems.append(("network.tubes", f"arm(s) {dup} (connector, arm) carry more than one tube end"))
        if self.K < 3:
            problems.append(("network.K", f"expected an integer >= 3 (two end points follow the arms), "
                             f"received {self.K}"))
        if self.M < 3:
            problems.append(("network.M", f"expected an integer >= 3, received {self.M}"))
        if not self.unit_mm > 0:
            problems.append(("network.unit_mm", f"expected a positive number, received {self.unit_mm!r}"))
        for k, st in enumerate(self.stages):
            bad = [v for v in st.variables if v not in VARIABLES]
            if bad or not st.variables:
                problems.append((f"network.stages[{k}].variables", f"expected a non-empty subset of "
                                 f"{list(VARIABLES)}, received {st.variables!r}"))
            badw = [w for w in st.weights if w not in WEIGHTS]
            if badw:
                problems.append((f"network.stages[{k}].weights", f"unknown term(s) {badw}; expected some of "
                                 f"{list(WEIGHTS)}"))
        if problems:
            raise DesignError(self.name or "network", problems)

    @property
    def num_connectors(self) -> int:
        return int(self.positions.shape[0])

    @property
    def num_tubes(self) -> int:
        return int(self.tubes.shape[0])

    def with_max_iterations(self, max_iterations: int | None) -> NetworkSpec:
        """A copy whose stages stop after at most ``max_iterations`` iterations each."""
        if max_iterations is None:
            return self
        stages = [replace(s, max_iterations=min(s.max_iterations, int(max_iterations))) for s in self.stages]
        return replace(self, stages=stages)


# -- the square antiprism: 8 vertices, 16 edges, 4-regular, vertex-transitive under its rotation group D4 ------------

def square_antiprism(radius: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, edges and the rotations of the square antiprism's symmetry group D4.

    All 16 edges have equal length. ``rotations[v]`` maps vertex 0 to vertex ``v`` and the
    graph onto itself, so one connector shape serves every vertex.

    Returns
    -------
    positions : (8, 3) float array
        Vertices 0-3 on the top square (angles ``k * 90`` deg), 4-7 on the bottom one
        (``45 + k * 90`` deg).
    edges : (16, 2) int array
    rotations : (8, 3, 3) float array

    Examples
    --------
    >>> P, E, R = square_antiprism()
    >>> L = np.linalg.norm(P[E[:, 0]] - P[E[:, 1]], axis=1)
    >>> len(E), bool(np.allclose(L, L[0])), np.bincount(E.ravel()).tolist()
    (16, True, [4, 4, 4, 4, 4, 4, 4, 4])
    >>> bool(np.allclose(np.einsum("vab,b->va", R, P[0]), P))
    True
    """
    h = radius * 2.0 ** 0.25 / 2.0  # equal edge lengths: 2 R^2 = (2 - sqrt 2) R^2 + 4 h^2
    ang = np.radians(np.r_[np.arange(4) * 90.0, 45.0 + np.arange(4) * 90.0])
    z = np.r_[np.full(4, h), np.full(4, -h)]
    P = np.c_[radius * np.cos(ang), radius * np.sin(ang), z]
    edges = [(k, (k + 1) % 4) for k in range(4)] + [(4 + k, 4 + (k + 1) % 4) for k in range(4)]
    edges += [(k, 4 + k) for k in range(4)] + [(k, 4 + (k - 1) % 4) for k in range(4)]

    def rz(deg):
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    a = np.radians(22.5)  # half turn about this horizontal axis swaps the squares, vertex 0 -> vertex 4
    axis = np.array([np.cos(a), np.sin(a), 0.0])
    flip = 2.0 * np.outer(axis, axis) - np.eye(3)
    rots = [rz(90.0 * k) for k in range(4)] + [rz(90.0 * k) @ flip for k in range(4)]
    return P, np.asarray(edges, dtype=int), np.asarray(rots)


def transitive_network(positions, edges, rotations, *, profile, arm_length: float, tilt_deg: float = 0.0,
                       twist_deg: float = 0.0) -> tuple[Connector, np.ndarray]:
    """One connector for a vertex-transitive graph and the tubes' arm indices.

    The arms of vertex 0 point to its neighbours, tilted by ``tilt_deg`` away from the
    graph's centre (the origin) so that the tubes bend; ``rotations[v]`` carries them to
    vertex ``v``. Each end polygon is ``profile`` with its ``u`` axis towards the outward
    direction, turned by ``twist_deg`` about the arm.

    Returns
    -------
    connector : Connector
        In the frame of vertex 0, centred at the origin.
    tubes : (E, 4) int array
        ``(u, a, v, b)`` per edge.
    """
    P = np.asarray(positions, dtype=float)
    E = np.asarray(edges, dtype=int)
    R = np.asarray(rotations, dtype=float)
    nbrs = [int(v) for u, v in E if u == 0] + [int(u) for u, v in E if v == 0]
    p0 = P[0]
    dirs, ups = [], []
    beta = np.radians(tilt_deg)
    for n in nbrs:
        e = P[n] - p0
        e = e / np.linalg.norm(e)
        out = p0 - (p0 @ e) * e
        out = out / np.linalg.norm(out)
        d = np.cos(beta) * e + np.sin(beta) * out
        up = out - (out @ d) * d
        dirs.append(d)
        ups.append(up / np.linalg.norm(up))
    tw = np.radians(twist_deg)
    prof = np.asarray(profile, dtype=float)
    c, s = np.cos(tw), np.sin(tw)
    prof = prof @ np.array([[c, s], [-s, c]])
    connector = Connector.from_profile(np.asarray(dirs), np.asarray(ups), arm_length, prof)

    def arm_to(u, v):
        # arm a of vertex u points (before tilting) to the image of neighbour a of vertex 0
        for a, n in enumerate(nbrs):
            if np.allclose(R[u] @ P[n], P[v], atol=1e-9 * max(1.0, np.abs(P).max())):
                return a
        raise ValueError(f"rotations[{u}] does not map the neighbours of vertex 0 onto those of vertex {u}")

    tubes = [(int(u), arm_to(u, v), int(v), arm_to(v, u)) for u, v in E]
    return connector, np.asarray(tubes, dtype=int)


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
    ctubes.design.schema.DesignError: network: network.K: expected an integer >= 3, received 'six'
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
        from ..design.load import apply_overrides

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
        from ..fabrication import FabricationOptions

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
