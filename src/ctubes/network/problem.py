"""The multi-tube problem of a network (section 5, Fig. 21): T open C-tubes between rigid connectors.

Every tube is a natural cubic spline of ``K`` control points sampled at ``M`` vertices. Its
two end control points are the centres of the two arms it joins, so they move with the
connectors; the ``K - 2`` interior ones are variables. The first cross-section is the start
arm's polygon itself and the first and last construction planes are the arms' end planes,
so the start matches exactly and the end cross-section lies in the far arm's plane. The
remaining mismatch, of the end cross-section to the far arm's polygon, is the end-match
term; the vertex correspondence is the reversed traversal ``i -> (s - i) mod N`` (the far
polygon is counter-clockwise about its own outward arm, which the tube enters against),
with the shift ``s`` chosen once from the initial M-tubes. Interior plane normals are the
bisectors (M-tubes, stage 1) or variables (stage 2). All tubes share ``(M, N)`` and are
swept at once by :func:`ctubes.construct_jax` under ``jax.vmap``.

Objective (each term the mean over tubes)::

    J = w_T T (eq. 5, to the initial curves) + w_E E (end match) + w_R R (eq. 8) + w_L L(P) (eq. 10)
        + w_A A (arm tangency: 1 - cos of the angle between the end edges and the arms, mean of both ends)

with ``E = sum_i |G_{i,M-1} - A_{s-i}|^2 / (2 N D^2)``, ``D`` the polygon's bounding-box diagonal.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import jax
import jax.numpy as jnp
import numpy as np

from ctubes import _jax  # noqa: F401  (float64)
from ctubes.core.construction import construct, construct_jax
from ctubes.core.mtube import bisector_normals_jax
from ctubes.core.spline import sampling_matrix
from ctubes.core.tube import Tube
from ctubes.errors import InvalidInputError
from ctubes.network.connectors import place, rotation_matrix, rotation_matrix_jax
from ctubes.network.spec import NetworkSpec
from ctubes.optimize.stage import NETWORK_TERMS, Stage
from ctubes.optimize.terms import TERMS, chamfer

__all__ = [
    "initial_state", "joint_mismatch", "network_tubes", "NetworkProblem", "NetworkState", "reversed_correspondence",
    "TERM_NAMES", "world_arms", "world_polygons",
]

TERM_NAMES = NETWORK_TERMS


@dataclass
class NetworkState:
    """Values of every network variable (full arrays), and the fixed data carried between stages.

    Attributes
    ----------
    control_points : (T, K, 3) float array
        Spline points of every tube; rows 0 and K-1 are overwritten by the arm centres.
    plane_normals : (T, M, 3) float array or None
        Interior construction-plane normals (rows 0 and M-1 are the arms'); None: bisectors.
    positions : (C, 3) float array
        Connector centres ``Y``.
    rotation_vectors : (C, 3) float array
        Connector rotations relative to the spec's initial orientations.
    targets : (T, M, 3) float array
        Initial directrices, the targets of eq. (5).
    shifts : (T,) int array
        End correspondence: tube vertex ``i`` meets far-arm vertex ``(shift - i) mod N``.
    """

    control_points: np.ndarray
    plane_normals: np.ndarray | None
    positions: np.ndarray
    rotation_vectors: np.ndarray
    targets: np.ndarray
    shifts: np.ndarray

    def to_dict(self) -> dict:
        return {"control_points": self.control_points.tolist(),
                "plane_normals": None if self.plane_normals is None else self.plane_normals.tolist(),
                "positions": self.positions.tolist(), "rotation_vectors": self.rotation_vectors.tolist(),
                "targets": self.targets.tolist(), "shifts": self.shifts.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> NetworkState:
        return cls(np.asarray(d["control_points"], dtype=float),
                   None if d.get("plane_normals") is None else np.asarray(d["plane_normals"], dtype=float),
                   np.asarray(d["positions"], dtype=float), np.asarray(d["rotation_vectors"], dtype=float),
                   np.asarray(d["targets"], dtype=float), np.asarray(d["shifts"], dtype=int))


def _hermite(p0, m0, p1, m1, t):
    t = np.asarray(t)[:, None]
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
    return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1


def world_arms(spec: NetworkSpec, positions, rotation_vectors):
    """Arm centres ``(C, A, 3)``, directions ``(C, A, 3)`` and polygons ``(C, A, N, 3)`` in the world (numpy)."""
    out = [place(spec.connector, y, rotation_matrix(w) @ r0)
           for y, w, r0 in zip(positions, rotation_vectors, spec.rotations, strict=True)]
    return tuple(np.asarray([o[k] for o in out]) for k in range(3))


def world_polygons(spec: NetworkSpec, state: NetworkState) -> np.ndarray:
    """(C, A, N, 3) float array: every arm's end polygon in the world at ``state``."""
    return world_arms(spec, state.positions, state.rotation_vectors)[2]


def _end_cross_sections(spec, Q, P, positions, rotation_vectors):
    """Numpy tubes' vertices ``(T, M, N, 3)`` (validated construction) and the far polygons ``(T, N, 3)``."""
    centers, dirs, polys = world_arms(spec, positions, rotation_vectors)
    tb = spec.tubes
    S = sampling_matrix(spec.K, spec.M, False)
    Q = np.array(Q, dtype=float)
    Q[:, 0], Q[:, -1] = centers[tb[:, 0], tb[:, 1]], centers[tb[:, 2], tb[:, 3]]
    X = np.einsum("mk,tkd->tmd", S, Q)
    Vs, Ps = [], []
    for t in range(spec.num_tubes):
        Pt = _bisectors_open(X[t]) if P is None else np.array(P[t], dtype=float)
        Pt[0], Pt[-1] = dirs[tb[t, 0], tb[t, 1]], -dirs[tb[t, 2], tb[t, 3]]
        Pt = Pt / np.linalg.norm(Pt, axis=1, keepdims=True)
        Vs.append(construct(X[t], polys[tb[t, 0], tb[t, 1]], Pt, np.ones(spec.M)))
        Ps.append(Pt)
    return Q, X, np.asarray(Ps), np.asarray(Vs), polys[tb[:, 2], tb[:, 3]], polys[tb[:, 0], tb[:, 1]]


def _bisectors_open(X):
    E = np.diff(X, axis=0)
    T = E / np.linalg.norm(E, axis=1, keepdims=True)
    P = np.vstack([T[0], T[:-1] + T[1:], T[-1]])
    return P / np.linalg.norm(P, axis=1, keepdims=True)


def reversed_correspondence(N: int, shift: int) -> np.ndarray:
    """``(N,)`` indices ``(shift - i) mod N``: far-polygon vertex met by tube vertex ``i``.

    >>> reversed_correspondence(4, 1).tolist()
    [1, 0, 3, 2]
    """
    return (int(shift) - np.arange(N)) % N


def initial_state(spec: NetworkSpec) -> NetworkState:
    """Initial curves and M-tubes: per tube a cubic Hermite curve leaving and entering along the arms.

    The curve from arm centre ``c0`` (direction ``d0``) to arm centre ``c1`` (direction ``d1``)
    has tangents ``handle * |c1 - c0| * d0`` and ``-handle * |c1 - c0| * d1``; its ``K``
    equispaced samples are the control points, and the sampled spline is the target of eq. (5).
    The end correspondence shift of every tube is the one that best matches its initial M-tube.

    Examples
    --------
    >>> from ctubes.design.network import fig21_spec
    >>> st = initial_state(fig21_spec())
    >>> st.control_points.shape, st.targets.shape, st.shifts.shape
    ((16, 6, 3), (16, 15, 3), (16,))
    """
    C = spec.num_connectors
    Y, W = spec.positions.copy(), np.zeros((C, 3))
    centers, dirs, _ = world_arms(spec, Y, W)
    tb = spec.tubes
    ts = np.linspace(0.0, 1.0, spec.K)
    Q = []
    for c0, a0, c1, a1 in tb:
        p0, p1 = centers[c0, a0], centers[c1, a1]
        L = spec.handle * np.linalg.norm(p1 - p0)
        Q.append(_hermite(p0, L * dirs[c0, a0], p1, -L * dirs[c1, a1], ts))
    Q = np.asarray(Q)
    Q, X, _, V, far, _ = _end_cross_sections(spec, Q, None, Y, W)
    N = spec.connector.N
    shifts = []
    for t in range(spec.num_tubes):
        costs = [np.sum((V[t, -1] - far[t][reversed_correspondence(N, s)]) ** 2) for s in range(N)]
        shifts.append(int(np.argmin(costs)))
    return NetworkState(Q, None, Y, W, X, np.asarray(shifts, dtype=int))


class NetworkProblem:
    """A compiled network stage: free-variable vector ``x`` to ``(J, dJ/dx, term values)``.

    Parameters
    ----------
    spec : NetworkSpec
    stage : Stage
        A ``kind = "network"`` stage; a term it does not list has weight 0 (``gluing_edges`` 1).
    state : NetworkState
        Values of everything (free variables start here, the others stay fixed).

    Attributes
    ----------
    x0 : (n,) float array
    term_names : tuple of str
    weights : (5,) float array
    """

    start_name = "state"  # what x0 is called in the driver's messages

    def __init__(self, spec: NetworkSpec, stage: Stage, state: NetworkState):
        if not isinstance(spec, NetworkSpec):
            raise InvalidInputError(f"spec: expected NetworkSpec, received {type(spec).__name__}")
        if not isinstance(stage, Stage) or stage.kind != "network":
            raise InvalidInputError(f"stage: expected a Stage of kind 'network', received {stage!r}")
        self.spec, self.stage, self.state = spec, stage, state
        T, K, M, C, N = spec.num_tubes, spec.K, spec.M, spec.num_connectors, spec.connector.N
        self.T, self.K, self.M, self.C, self.N = T, K, M, C, N
        free = set(stage.variables)
        self.free = {v: v in free for v in ("control_points", "plane_normals", "positions", "rotations")}
        self.p_mode = "free" if self.free["plane_normals"] else ("fixed" if state.plane_normals is not None
                                                                  else "bisector")
        if state.control_points.shape != (T, K, 3):
            raise InvalidInputError(f"state.control_points: expected shape ({T}, {K}, 3), received "
                                    f"{state.control_points.shape}")
        Q, X, P, V, _, _ = _end_cross_sections(spec, state.control_points, state.plane_normals, state.positions,
                                               state.rotation_vectors)
        P0 = P if state.plane_normals is None else np.asarray(state.plane_normals, dtype=float)
        blocks, offset = [], 0
        for name, value in (("control_points", Q[:, 1:-1]), ("plane_normals", P0[:, 1:-1]),
                            ("positions", state.positions), ("rotations", state.rotation_vectors)):
            if self.free[name]:
                blocks.append((name, offset, value.shape))
                offset += int(np.prod(value.shape))
        if offset == 0:
            raise InvalidInputError(f"stage {stage.name!r}: no free variables")
        self.blocks = blocks
        self.size = offset
        init = {"control_points": Q[:, 1:-1], "plane_normals": P0[:, 1:-1], "positions": state.positions,
                "rotations": state.rotation_vectors}
        self.x0 = np.concatenate([np.asarray(init[n], dtype=float).reshape(-1) for n, _, _ in blocks])
        w = stage.weights()
        self.term_names = TERM_NAMES
        self.weights = np.array([w.get(n, 0.0) for n in TERM_NAMES])
        prof = spec.connector.polygons[0]
        con = spec.connector
        # D: bounding-box diagonal of the polygon in its own plane (eqs. 6, 7)
        u, v = prof[1] - prof[0], prof[2] - prof[0]
        e1 = u / np.linalg.norm(u)
        e2 = v - (v @ e1) * e1
        e2 /= np.linalg.norm(e2)
        rel = prof - prof.mean(axis=0)
        uv = np.c_[rel @ e1, rel @ e2]
        self.D = float(np.linalg.norm(uv.max(axis=0) - uv.min(axis=0)))
        tg = state.targets
        B = np.linalg.norm(tg.max(axis=1) - tg.min(axis=1), axis=1)
        tb = spec.tubes
        self.perm = np.asarray([reversed_correspondence(N, s) for s in state.shifts])
        self.consts = {
            "S": jnp.asarray(sampling_matrix(K, M, False)),
            "Q": jnp.asarray(Q), "P": jnp.asarray(P0), "Y": jnp.asarray(state.positions),
            "W": jnp.asarray(state.rotation_vectors), "R0": jnp.asarray(spec.rotations),
            "centers": jnp.asarray(con.centers), "dirs": jnp.asarray(con.directions),
            "polys": jnp.asarray(con.polygons), "targets": jnp.asarray(tg), "B2": jnp.asarray(B * B),
            "D2": jnp.asarray(self.D**2), "weights": jnp.asarray(self.weights), "l_min": jnp.asarray(spec.l_min),
        }
        self._idx = {"c0": tb[:, 0], "a0": tb[:, 1], "c1": tb[:, 2], "a1": tb[:, 3]}
        self._compiled = None
        self.compile_s = 0.0

    # -- x to geometry ----------------------------------------------------------------------------------------
    def unpack(self, x, c=None):
        """Full ``Q_interior (T, K-2, 3), P (T, M, 3) or None, Y (C, 3), W (C, 3)`` from ``x`` (JAX)."""
        c = self.consts if c is None else c
        vals = {"control_points": c["Q"][:, 1:-1], "plane_normals": c["P"], "positions": c["Y"],
                "rotations": c["W"]}
        for name, off, shape in self.blocks:
            part = x[off:off + int(np.prod(shape))].reshape(shape)
            if name == "plane_normals":
                part = vals["plane_normals"].at[:, 1:-1].set(part)
            vals[name] = part
        P = None if self.p_mode == "bisector" else vals["plane_normals"]
        return vals["control_points"], P, vals["positions"], vals["rotations"]

    def geometry(self, x, c=None):
        """Every array of the network at ``x`` (JAX): ``X, P, V, G0, far, Q, Y, R``."""
        c = self.consts if c is None else c
        Qi, P_raw, Y, W = self.unpack(x, c)
        R = jax.vmap(rotation_matrix_jax)(W) @ c["R0"]
        centers = Y[:, None, :] + jnp.einsum("cij,aj->cai", R, c["centers"])
        dirs = jnp.einsum("cij,aj->cai", R, c["dirs"])
        polys = Y[:, None, None, :] + jnp.einsum("cij,anj->cani", R, c["polys"])
        ix = self._idx
        start, end = centers[ix["c0"], ix["a0"]], centers[ix["c1"], ix["a1"]]
        Q = jnp.concatenate([start[:, None], Qi, end[:, None]], axis=1)
        X = jnp.einsum("mk,tkd->tmd", c["S"], Q)
        if P_raw is None:
            P_raw = jax.vmap(lambda Xt: bisector_normals_jax(Xt, False))(X)
        P_raw = P_raw.at[:, 0].set(dirs[ix["c0"], ix["a0"]]).at[:, -1].set(-dirs[ix["c1"], ix["a1"]])
        P = P_raw / jnp.linalg.norm(P_raw, axis=-1, keepdims=True)
        G0 = polys[ix["c0"], ix["a0"]]
        apex = jnp.ones(self.M)
        V = jax.vmap(lambda Xt, Gt, Pt: construct_jax(Xt, Gt, Pt, apex))(X, G0, P)
        far = polys[ix["c1"], ix["a1"]]
        far = jnp.take_along_axis(far, jnp.asarray(self.perm)[:, :, None], axis=1)
        return {"X": X, "P": P, "V": V, "G0": G0, "far": far, "Q": Q, "Y": Y, "R": R}

    def term_values(self, x, c=None):
        """(5,) unweighted term values, each the mean over tubes (JAX)."""
        c = self.consts if c is None else c
        g = self.geometry(x, c)
        X, V, P = g["X"], g["V"], g["P"]
        fit = jax.vmap(chamfer)(X, c["targets"]) / (2.0 * c["B2"])  # eq. (5)
        end = jnp.sum((V[:, -1] - g["far"]) ** 2, axis=(1, 2)) / (2.0 * self.N * c["D2"])
        gluing_eval = TERMS["gluing_edges"].evaluate
        glue = jax.vmap(lambda Vt, Xt: gluing_eval({"V": Vt, "X": Xt}, {"l_min": c["l_min"]}, None))(V, X)  # (8)
        smooth = jnp.sum((P[:, 2:] + P[:, :-2] - 2.0 * P[:, 1:-1]) ** 2, axis=(1, 2))  # eq. (10)
        # the tube continues its arms: first and last directrix edges along the arm directions
        # (the end planes are the arms', so their normals P[:, 0], P[:, -1] are those directions)
        t0 = (X[:, 1] - X[:, 0]) / jnp.linalg.norm(X[:, 1] - X[:, 0], axis=-1, keepdims=True)
        t1 = (X[:, -1] - X[:, -2]) / jnp.linalg.norm(X[:, -1] - X[:, -2], axis=-1, keepdims=True)
        tangency = 1.0 - 0.5 * (jnp.sum(t0 * P[:, 0], axis=-1) + jnp.sum(t1 * P[:, -1], axis=-1))
        return jnp.stack([jnp.mean(fit), jnp.mean(end), jnp.mean(glue), jnp.mean(smooth), jnp.mean(tangency)])

    def objective(self, x, c=None):
        c = self.consts if c is None else c
        values = self.term_values(x, c)
        return jnp.dot(c["weights"], values), values

    def compile(self) -> float:
        """Compile the value-and-gradient once; returns the seconds it took."""
        if self._compiled is None:
            import time

            t0 = time.perf_counter()

            def flat(x, c):
                (J, values), grad = jax.value_and_grad(self.objective, has_aux=True)(x, c)
                return jnp.concatenate([J[None], values, grad])

            self._compiled = jax.jit(flat)
            self._compiled(self.x0, self.consts).block_until_ready()
            self.compile_s = time.perf_counter() - t0
        return self.compile_s

    def value_and_grad(self, x):
        """``(J, grad (n,), term values (4,))`` as numpy."""
        self.compile()
        out = np.asarray(self._compiled(np.asarray(x, dtype=float), self.consts))
        T = len(self.term_names)
        return float(out[0]), out[1 + T:], out[1:1 + T]

    def name_values(self, values) -> dict:
        return {n: float(v) for n, v, w in zip(self.term_names, values, self.weights, strict=True) if w > 0}

    # -- back to a state --------------------------------------------------------------------------------------
    def state_from(self, x) -> NetworkState:
        """The :class:`NetworkState` at ``x`` (end control points at the arm centres)."""
        if getattr(self, "_arrays", None) is None:
            self._arrays = jax.jit(lambda x, c: {k: v for k, v in self.geometry(x, c).items() if k in "QPY"}
                                   | {"W": self.unpack(x, c)[3]})
        g = {k: np.asarray(v) for k, v in self._arrays(jnp.asarray(x, dtype=float), self.consts).items()}
        P_out = None if self.p_mode == "bisector" else g["P"]
        return replace(self.state, control_points=g["Q"], plane_normals=P_out, positions=g["Y"],
                       rotation_vectors=g["W"])

    params_from = state_from  # the name the stage solver uses for every kind of problem


def network_tubes(spec: NetworkSpec, state: NetworkState) -> list[Tube]:
    """The tubes of a network state, built with the validated construction (numpy).

    Returns
    -------
    list of Tube
        ``meta`` holds ``tube`` (index), ``start`` and ``end`` ``(connector, arm)``.
    """
    _, X, P, V, _, _ = _end_cross_sections(spec, state.control_points, state.plane_normals, state.positions,
                                           state.rotation_vectors)
    tubes = []
    for t in range(spec.num_tubes):
        c0, a0, c1, a1 = (int(v) for v in spec.tubes[t])
        tubes.append(Tube(X[t], V[t], P[t], np.ones(spec.M), True,
                          {"tube": t, "start": (c0, a0), "end": (c1, a1)}))
    return tubes


def joint_mismatch(spec: NetworkSpec, state: NetworkState) -> list[dict]:
    """Mismatch at every joint, in model units and in mm at the design's size.

    The mismatch of a joint is the largest distance between a vertex of the tube's end
    cross-section and the corresponding vertex of the arm's polygon (reversed traversal at
    the far end).

    Returns
    -------
    list of dict
        Two per tube (``end`` ``"start"`` and ``"end"``): ``tube, end, connector, arm, mismatch, mismatch_mm``.
    """
    _, _, _, V, far, near = _end_cross_sections(spec, state.control_points, state.plane_normals,
                                                state.positions, state.rotation_vectors)
    out = []
    N = spec.connector.N
    for t in range(spec.num_tubes):
        c0, a0, c1, a1 = (int(v) for v in spec.tubes[t])
        d0 = float(np.max(np.linalg.norm(V[t, 0] - near[t], axis=1)))
        d1 = float(np.max(np.linalg.norm(V[t, -1] - far[t][reversed_correspondence(N, state.shifts[t])], axis=1)))
        out.append({"tube": t, "end": "start", "connector": c0, "arm": a0, "mismatch": d0,
                    "mismatch_mm": d0 * spec.unit_mm})
        out.append({"tube": t, "end": "end", "connector": c1, "arm": a1, "mismatch": d1,
                    "mismatch_mm": d1 * spec.unit_mm})
    return out
