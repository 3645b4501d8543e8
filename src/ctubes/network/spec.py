"""Tube networks (Fig. 21): :class:`NetworkSpec` (connectors, tubes, stages), network stages and the graph builders.

``ctubes.design.network`` reads a network design file into a :class:`NetworkSpec`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ctubes.errors import DesignError, InvalidInputError
from ctubes.network.connectors import Connector
from ctubes.optimize.stage import NETWORK_TERMS, NETWORK_VARIABLES, NetworkTerm, Stage

__all__ = ["DEFAULT_WEIGHTS", "VARIABLES", "WEIGHTS", "NetworkSpec", "network_stage", "square_antiprism",
           "transitive_network"]

VARIABLES = NETWORK_VARIABLES
WEIGHTS = NETWORK_TERMS
#: Weight of every network term a stage does not set (``normal_smoothness`` only counts with free plane normals).
DEFAULT_WEIGHTS = {"target_fit": 1.0, "end_match": 100.0, "gluing_edges": 1.0, "normal_smoothness": 0.01,
                   "arm_tangency": 0.0}


def network_stage(name: str, variables, weights=None, max_iterations: int = 1000, gtol: float = 1e-5,
                  ftol: float = 1e-10) -> Stage:
    """A network :class:`ctubes.optimize.Stage` from the weights of a design file's ``[[network.stages]]``.

    Parameters
    ----------
    name : str
    variables : list of str
        Subset of ``control_points`` (interior spline points of every tube), ``plane_normals``
        (interior plane normals; the end planes are the arms'), ``positions`` (connector
        centres ``Y``) and ``rotations`` (connector rotation vectors).
    weights : dict, optional
        ``target_fit`` (eq. 5), ``end_match`` (end cross-section to arm polygon),
        ``gluing_edges`` (eq. 8, always on), ``normal_smoothness`` (eq. 10, used when
        plane normals are free) and ``arm_tangency`` (end edges along the arms); the others
        take :data:`DEFAULT_WEIGHTS`.
    max_iterations : int
    gtol, ftol : float
        L-BFGS-B stopping rules, as in Table 1.

    Returns
    -------
    Stage
        ``kind = "network"``, with one term per positive weight (and ``gluing_edges`` always).

    Examples
    --------
    >>> s = network_stage("mtube", ["control_points", "positions"], {"arm_tangency": 10.0})
    >>> [(t.name, t.weight) for t in s.terms]
    [('target_fit', 1.0), ('end_match', 100.0), ('gluing_edges', 1.0), ('arm_tangency', 10.0)]
    """
    w = dict(DEFAULT_WEIGHTS)
    w.update({k: float(v) for k, v in (weights or {}).items()})
    if "plane_normals" not in variables:
        w["normal_smoothness"] = 0.0
    terms = [NetworkTerm(n, w[n]) for n in NETWORK_TERMS if w[n] > 0 or n == "gluing_edges"]
    return Stage(name, list(variables), terms=terms, max_iterations=max_iterations, gtol=gtol, ftol=ftol,
                 kind="network")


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
    stages : list of Stage
        ``kind = "network"`` stages (:func:`network_stage`).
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
            if not (isinstance(st, Stage) and st.kind == "network"):
                problems.append((f"network.stages[{k}]", f"expected a Stage of kind 'network', received {st!r}"))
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
        raise InvalidInputError(f"rotations[{u}] does not map the neighbours of vertex 0 onto those of vertex {u}")

    tubes = [(int(u), arm_to(u, v), int(v), arm_to(v, u)) for u, v in E]
    return connector, np.asarray(tubes, dtype=int)


