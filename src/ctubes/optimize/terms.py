"""Objective terms of sections 4.3 to 4.5 and 5, and their registry :data:`TERMS`.

Every term is a pure JAX function of the tube's arrays (``state``: control points
``Q``, directrix ``X``, unit plane normals ``P`` and the free vectors ``P_raw``,
apex values ``a``, ``theta``, ``scale``, gluing-curve vertices ``V (M, N, 3)``) and
of static data prepared once per stage from the term's arguments. Weights are
dimensionless: lengths are divided by the target's bounding-box diagonal ``B``
or the generatrix's ``D`` as in eqs. (5)-(7).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from ctubes.core.mtube import bisector_normals_jax
from ctubes.errors import InvalidInputError
from ctubes.optimize import chamfer_distance
from ctubes.optimize.chamfer_distance import chamfer, chamfer_at, closest_points
from ctubes.optimize.geometry import point_triangle_squared_distance, quad_centroids, quad_normals
from ctubes.tolerances import TINY

__all__ = ["ArgInfo", "chamfer", "cross_section_diameters", "Term", "TermInfo", "TERMS"]


@dataclass(frozen=True)
class ArgInfo:
    """One argument of an objective term: its type (as a short string), default, whether required, and a doc line."""

    type: str
    default: Any = None
    required: bool = False
    doc: str = ""


@dataclass(frozen=True)
class TermInfo:
    """Registry entry of an objective term.

    ``prepare(ctx, args) -> data`` runs once per stage on the host, ``evaluate(state, data, dyn)``
    inside jit; ``host(state[host_needs], data) -> dyn`` (optional) runs before each evaluation outside jit
    and reads the current directrix (``host_needs = "X"``) or gluing-curve vertices (``"V"``); ``evaluate``
    then receives its result as ``dyn`` (None when ``data["_host"]`` is False: no hook for that data). Keys of
    ``data`` starting with ``_`` are host-only (search trees) and never enter the compiled function.
    """

    name: str
    equation: str
    summary: str
    args: dict[str, ArgInfo]
    prepare: Callable = field(repr=False, compare=False, default=None)
    evaluate: Callable = field(repr=False, compare=False, default=None)
    host: Callable | None = field(repr=False, compare=False, default=None)
    host_needs: str = "V"


@dataclass
class Term:
    """One weighted term of the objective: ``weight * TERMS[name](tube; **args)``.

    Examples
    --------
    >>> Term("closure_exact", 10.0, {"shift": 1}).resolved_args()
    {'shift': 1}
    """

    name: str
    weight: float = 1.0
    args: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.name not in TERMS:
            raise InvalidInputError(f"term: unknown term {self.name!r}; expected one of {sorted(TERMS)}")
        try:
            self.weight = float(self.weight)
        except (TypeError, ValueError):
            raise InvalidInputError(f"term {self.name!r}: weight must be a number, received {self.weight!r}") from None
        if not np.isfinite(self.weight) or self.weight < 0:
            raise InvalidInputError(f"term {self.name!r}: weight must be finite and >= 0, received {self.weight!r}")
        self.args = dict(self.args or {})
        info = TERMS[self.name]
        unknown = set(self.args) - set(info.args)
        if unknown:
            raise InvalidInputError(f"term {self.name!r}: unknown argument(s) {sorted(unknown)}; expected some of "
                                    f"{sorted(info.args) or 'none'}")
        missing = [k for k, a in info.args.items() if a.required and k not in self.args]
        if missing:
            raise InvalidInputError(f"term {self.name!r}: missing required argument(s) {missing}")

    def resolved_args(self) -> dict:
        """Arguments with defaults filled in."""
        info = TERMS[self.name]
        return {k: self.args.get(k, a.default) for k, a in info.args.items()}

    def to_dict(self) -> dict:
        return {"name": self.name, "weight": self.weight, "args": dict(self.args)}

    @classmethod
    def from_dict(cls, data: dict) -> Term:
        return cls(data["name"], data.get("weight", 1.0), data.get("args", {}))


# -- helpers ---------------------------------------------------------------------------------------------------

def _points(name: str, value, shape_hint: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or not np.isfinite(arr).all():
        raise InvalidInputError(f"{name}: expected finite points of shape {shape_hint}, received shape {arr.shape}")
    return arr


def _indices(name: str, value, size: int) -> np.ndarray:
    idx = np.asarray(value, dtype=int).reshape(-1)
    if idx.size == 0 or (idx < -size).any() or (idx >= size).any():
        raise InvalidInputError(f"{name}: expected indices in [-{size}, {size}), received {value!r}")
    return idx % size


def _strip(name: str, value, ctx) -> int:
    S = ctx.N if ctx.closed_generatrix else ctx.N - 1
    s = int(value)
    if not -S <= s < S:
        raise InvalidInputError(f"{name}: strip index {value!r} out of range for {S} strips")
    return s % S


def _quad(name: str, value, ctx) -> tuple[int, int]:
    try:
        s, j = (int(v) for v in value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name}: expected [strip, j], received {value!r}") from None
    if not -(ctx.M - 1) <= j < ctx.M - 1:
        raise InvalidInputError(f"{name}: quad index j={j} out of range for {ctx.M - 1} quads per strip")
    return _strip(name, s, ctx), j % (ctx.M - 1)


def _bbox_diag(points) -> float:
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


def _fit_vertices(ctx, mask) -> np.ndarray:
    if mask is None:
        # a closed directrix's last vertex repeats the first: count it once
        return np.arange(ctx.M - 1 if ctx.closed else ctx.M)
    return _indices("mask", mask, ctx.M)


def _second_differences(Y, closed: bool):
    if closed:
        Z = Y[:-1]  # the seam vertex appears once
        return jnp.roll(Z, -1, axis=0) + jnp.roll(Z, 1, axis=0) - 2.0 * Z
    return Y[2:] + Y[:-2] - 2.0 * Y[1:-1]


# -- T: target fit, eq. (5) ---------------------------------------------------------------------------------

def _prep_target(ctx, args):
    mask = _fit_vertices(ctx, args["mask"])
    if args["target"] is None:
        target = ctx.X0[mask]
    else:
        target = _points("target_fit.target", args["target"], "(T, 3)")
    B = _bbox_diag(target)
    data = {"mask": mask, "target": np.asarray(target), "B2": B * B}
    if len(mask) * len(target) > chamfer_distance.DENSE_CHAMFER_MAX:
        data["_tree"] = cKDTree(target)
    else:
        data["_host"] = False
    return data


def _host_target(X, data):
    return closest_points(np.asarray(X)[data["mask"]], data["target"], data["_tree"])


def _eval_target(state, data, dyn):
    """T = d(X, X_target) / (2 B^2), eq. (5); B is the target's bounding-box diagonal."""
    A, B = state["X"][data["mask"]], data["target"]
    if dyn is None:
        return chamfer(A, B) / (2.0 * data["B2"])
    return chamfer_at(A, B, *dyn) / (2.0 * data["B2"])


def _prep_pointwise(ctx, args):
    mask = _fit_vertices(ctx, args["mask"])
    if args["target"] is None:
        target = ctx.X0
    else:
        target = _points("pointwise_fit.target", args["target"], f"({ctx.M}, 3)")
        if target.shape[0] != ctx.M:
            raise InvalidInputError(f"pointwise_fit.target: expected {ctx.M} points (one per directrix vertex), "
                                    f"received {target.shape[0]}")
    B = _bbox_diag(target[mask])
    return {"mask": mask, "target": np.asarray(target[mask]), "B2": B * B}


def _eval_pointwise(state, data, dyn):
    """Pointwise variant of eq. (5): mean |X_j - X_target,j|^2 / (2 B^2) over the masked vertices."""
    d2 = jnp.sum((state["X"][data["mask"]] - data["target"]) ** 2, axis=-1)
    return jnp.mean(d2) / (2.0 * data["B2"])


# -- C, C~: closure, eqs. (6), (7) ----------------------------------------------------------------------------

def _prep_closure(ctx, args):
    if not ctx.closed:
        raise InvalidInputError("closure: the directrix is open; closure terms need a closed directrix (a curve "
                                "from points or a file is open unless directrix.closed = true)")
    return {"D2": ctx.D**2}


def _eval_closure(state, data, dyn):
    """C = d(G[0], G[-1]) / (2 D^2), eq. (6): zero for any cyclic match of the end cross-sections."""
    V = state["V"]
    return chamfer(V[0], V[-1]) / (2.0 * data["D2"])


def _prep_closure_exact(ctx, args):
    data = _prep_closure(ctx, args)
    shift = int(args["shift"])
    data["perm"] = np.roll(np.arange(ctx.N), -shift)
    return data


def _eval_closure_exact(state, data, dyn):
    """C~ = sum_i |G[0, i + shift] - G[-1, i]|^2 / (2 N D^2), eq. (7), shift 0 being the paper's."""
    V = state["V"]
    N = V.shape[1]
    return jnp.sum((V[0][data["perm"]] - V[-1]) ** 2) / (2.0 * N * data["D2"])


# -- R: gluing edges, eq. (8) -----------------------------------------------------------------------------------

def _prep_gluing(ctx, args):
    l_min = float(args["l_min"])
    if not np.isfinite(l_min) or l_min < 0:
        raise InvalidInputError(f"gluing_edges.l_min: expected a number >= 0, received {args['l_min']!r}")
    return {"l_min": l_min}


def _eval_gluing(state, data, dyn):
    """R = sum min(0, l_ij / |X_j+1 - X_j| - l_min)^2 / (2 N M), eq. (8), with l relative to the directrix edge."""
    V, X = state["V"], state["X"]
    E = V[1:] - V[:-1]
    T = X[1:] - X[:-1]
    t_len = jnp.linalg.norm(T, axis=-1)
    # l_ij relative to the directrix edge, so l_min is dimensionless; the sign is
    # sign(E . T) as in eq. (8), written as a ratio to keep it differentiable.
    along = jnp.sum(E * T[:, None, :], axis=-1) / t_len[:, None]
    length = jnp.linalg.norm(E, axis=-1)
    signed = jnp.where(along >= 0, length, -length) / t_len[:, None]
    M1, N = signed.shape
    return jnp.sum(jnp.minimum(0.0, signed - data["l_min"]) ** 2) / (2.0 * N * (M1 + 1))


# -- L(P), L(a), unit normals: eqs. (10), (13) -----------------------------------------------------------------

def _prep_none(ctx, args):
    return {"closed": ctx.closed}


def _eval_normal_smooth(state, data, dyn):
    """L(P) = sum_j |P_j+1 + P_j-1 - 2 P_j|^2 of the unit normals, eq. (10) (cyclic when closed)."""
    return jnp.sum(_second_differences(state["P"], data["closed"]) ** 2)


def _eval_apex_smooth(state, data, dyn):
    """L(a) = sum_j (a_j+1 + a_j-1 - 2 a_j)^2, eq. (13) (cyclic over the steps when closed)."""
    a = state["a"]
    if data["closed"]:
        a = jnp.concatenate([a[1:], a[1:2]])  # a[0] is unused: smooth the steps cyclically
    return jnp.sum(_second_differences(a, data["closed"]) ** 2)


def _eval_unit(state, data, dyn):
    """mean (|P_raw|^2 - 1)^2: fixes the free normals' length, which the construction ignores."""
    n2 = jnp.sum(state["P_raw"] ** 2, axis=-1)
    return jnp.mean((n2 - 1.0) ** 2)


# -- D: diameter, eq. (12) --------------------------------------------------------------------------------------

def _diameters(V, X, closed: bool, xp=jnp):
    B = bisector_normals_jax(X, closed, xp=xp)
    rel = V - X[:, None, :]
    perp = rel - xp.sum(rel * B[:, None, :], axis=-1, keepdims=True) * B[:, None, :]
    diff = perp[:, :, None, :] - perp[:, None, :, :]
    d2 = xp.sum(diff**2, axis=-1)
    N = V.shape[1]
    iu, ju = np.triu_indices(N, 1)
    return xp.sqrt(xp.max(d2[:, iu, ju], axis=-1))


def cross_section_diameters(vertices, directrix, closed: bool) -> np.ndarray:
    """Diameters ``d_j`` of eq. (12): largest distance between cross-section vertices on the bisecting plane.

    Parameters
    ----------
    vertices : (M, N, 3) float array
    directrix : (M, 3) float array
    closed : bool

    Returns
    -------
    (M,) float array
    """
    # numpy: eager JAX would compile some thirty small programs the first time (0.5 s CPU)
    return _diameters(np.asarray(vertices, dtype=float), np.asarray(directrix, dtype=float), closed, xp=np)


def _prep_diameter(ctx, args):
    target = args["target"]
    if target is None:
        first = np.repeat(ctx.G0[None], ctx.M, axis=0)  # only row 0 is meaningful
        target = float(cross_section_diameters(first, ctx.X0, ctx.closed)[0])
    t = np.asarray(target, dtype=float)
    if t.ndim == 0:
        t = np.full(ctx.M, float(t))
    if t.shape != (ctx.M,) or not np.isfinite(t).all() or (t <= 0).any():
        raise InvalidInputError(f"diameter.target: expected a positive number or {ctx.M} positive numbers, "
                                f"received shape {t.shape}")
    return {"target": np.asarray(t), "closed": ctx.closed}


def _eval_diameter(state, data, dyn):
    """D = mean ((d_j - target_j) / target_j)^2 / 2, eq. (12) made relative; d_j on the bisecting plane."""
    d = _diameters(state["V"], state["X"], data["closed"])
    # relative to the target, so that the weight is dimensionless
    return 0.5 * jnp.mean(((d - data["target"]) / data["target"]) ** 2)


# -- S: surface alignment, eq. (15) ----------------------------------------------------------------------------

def _prep_surface(ctx, args):
    if args["mesh"] is not None:
        import gpytoolbox  # a second to import: only for designs with a surface term

        if not os.path.isfile(args["mesh"]):  # a folder, a pipe or /dev/zero would hang or exhaust memory
            raise InvalidInputError(f"surface.mesh: {str(args['mesh'])!r} is not a regular file (missing, a folder, "
                                    "a pipe or a device); expected a triangle mesh file (OBJ, PLY, ...)")
        try:
            Vm, Fm = gpytoolbox.read_mesh(str(args["mesh"]))
        except Exception as exc:  # noqa: BLE001  (any reader failure is bad input)
            raise InvalidInputError(f"surface.mesh: could not read {args['mesh']!r}: {exc}") from None
    elif args["vertices"] is not None and args["faces"] is not None:
        Vm = np.asarray(args["vertices"], dtype=float)
        Fm = np.asarray(args["faces"], dtype=np.int64)
    else:
        raise InvalidInputError("surface: give either 'mesh' (a file) or both 'vertices' and 'faces'")
    if Vm.ndim != 2 or Vm.shape[1] != 3 or Fm.ndim != 2 or Fm.shape[1] != 3 or len(Fm) == 0:
        raise InvalidInputError(f"surface: expected (n, 3) vertices and (m, 3) triangles, received {Vm.shape} and "
                                f"{Fm.shape}")
    if Fm.min() < 0 or Fm.max() >= len(Vm):
        raise InvalidInputError("surface.faces: index out of range of the vertices")
    curves = _indices("surface.curves", args["curves"], ctx.N)
    tris = Vm[Fm]
    return {"curves": curves, "tris": np.asarray(tris), "V_mesh": np.ascontiguousarray(Vm),
            "F_mesh": np.ascontiguousarray(Fm.astype(np.int32)), "D2": ctx.D**2}


def _host_surface(V, data):
    import gpytoolbox  # a second to import: only for designs with a surface term

    pts = np.ascontiguousarray(np.asarray(V)[:, data["curves"]].reshape(-1, 3))
    _, idx, _ = gpytoolbox.squared_distance(pts, data["V_mesh"], data["F_mesh"], use_cpp=True)
    return np.asarray(idx, dtype=np.int32).reshape(-1)


def _eval_surface(state, data, dyn):
    """S = mean d_S(G_ij)^2 / (2 D^2) over the chosen gluing curves, eq. (15)."""
    pts = state["V"][:, data["curves"]].reshape(-1, 3)
    tri = data["tris"][dyn]
    d2 = point_triangle_squared_distance(pts, tri[:, 0], tri[:, 1], tri[:, 2])
    return 0.5 * jnp.mean(d2) / data["D2"]


# -- A, tangency, quad distance: eq. (16) and Fig. 16 -------------------------------------------------------------

def _prep_orientation(ctx, args):
    s = _strip("orientation.strip", args["strip"], ctx)
    j = _indices("orientation.quads", args["quads"], ctx.M - 1)
    d = np.asarray(args["directions"], dtype=float)
    if d.shape == (3,):
        d = np.tile(d, (len(j), 1))
    if d.shape != (len(j), 3) or not np.isfinite(d).all() or (np.linalg.norm(d, axis=1) == 0).any():
        raise InvalidInputError(f"orientation.directions: expected one non-zero (3,) direction or {len(j)} of them, "
                                f"received shape {d.shape}")
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return {"strip": s, "j": j, "dirs": np.asarray(d), "cg": ctx.closed_generatrix}


def _eval_orientation(state, data, dyn):
    """A = sum_j (1 - n_j . n_bar_j)^2 / (2 |J|), eq. (16)."""
    n = quad_normals(state["V"], data["strip"], data["j"], data["cg"])
    return 0.5 * jnp.mean((1.0 - jnp.sum(n * data["dirs"], axis=-1)) ** 2)


def _prep_pair(ctx, args, name):
    (sa, ja), (sb, jb) = _quad(f"{name}.quad_a", args["quad_a"], ctx), _quad(f"{name}.quad_b", args["quad_b"], ctx)
    return {"sa": sa, "ja": np.array([ja]), "sb": sb, "jb": np.array([jb]), "cg": ctx.closed_generatrix}


def _prep_tangency(ctx, args):
    data = _prep_pair(ctx, args, "tangency")
    data["sign"] = -1.0 if bool(args["opposite"]) else 1.0
    return data


def _eval_tangency(state, data, dyn):
    """(1 + n_a . n_b)^2 / 2 (or with -1 for equal normals): eq. (16) with another quad's normal."""
    na = quad_normals(state["V"], data["sa"], data["ja"], data["cg"])[0]
    nb = quad_normals(state["V"], data["sb"], data["jb"], data["cg"])[0]
    return 0.5 * (1.0 - data["sign"] * jnp.dot(na, nb)) ** 2


def _prep_quad_distance(ctx, args):
    data = _prep_pair(ctx, args, "quad_distance")
    dist = float(args["distance"])
    if not np.isfinite(dist):
        raise InvalidInputError(f"quad_distance.distance: expected a finite length, received {args['distance']!r}")
    data.update(distance=dist, one_sided=bool(args["one_sided"]), D2=ctx.D**2)
    return data


def _eval_quad_distance(state, data, dyn):
    """(min(0, s - d))^2 / (2 D^2), s the centroid distance signed by quad a's normal (Fig. 16)."""
    V = state["V"]
    ca = quad_centroids(V, data["sa"], data["ja"], data["cg"])[0]
    cb = quad_centroids(V, data["sb"], data["jb"], data["cg"])[0]
    na = quad_normals(V, data["sa"], data["ja"], data["cg"])[0]
    delta = cb - ca
    dist = jnp.sqrt(jnp.sum(delta**2) + TINY)
    # negative when quad b lies behind quad a's outward normal: a penetrated state
    signed = jnp.where(jnp.dot(delta, na) >= 0, dist, -dist)
    gap = signed - data["distance"]
    if data["one_sided"]:
        gap = jnp.minimum(gap, 0.0)
    return 0.5 * gap**2 / data["D2"]


# -- self repulsion (Fig. 16) ---------------------------------------------------------------------------------

def _prep_repulsion(ctx, args):
    d = float(args["distance"])
    if not np.isfinite(d) or d <= 0:
        raise InvalidInputError(f"self_repulsion.distance: expected a positive length, received {args['distance']!r}")
    X = ctx.X0[:-1] if ctx.closed else ctx.X0
    n = len(X)
    seg = np.linalg.norm(np.diff(ctx.X0, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)][:n]
    total = float(seg.sum())
    arc = np.abs(s[:, None] - s[None, :])
    if ctx.closed:
        arc = np.minimum(arc, total - arc)
    if args["gap"] is None:
        far = arc > np.pi * d  # closer along the curve than a half-turn of radius d is a neighbour, not a contact
    else:
        idx = np.arange(n)
        k = np.abs(idx[:, None] - idx[None, :])
        if ctx.closed:
            k = np.minimum(k, n - k)
        far = k > int(args["gap"])
    iu, ju = np.nonzero(np.triu(far, 1))
    return {"i": iu, "j": ju, "d": d, "n": n}


def _eval_repulsion(state, data, dyn):
    """sum over far pairs min(0, |X_j - X_k| / d - 1)^2 / (2 M): self-repulsion of Fig. 16."""
    X = state["X"]
    diff = X[data["i"]] - X[data["j"]]
    dist = jnp.sqrt(jnp.sum(diff**2, axis=-1) + TINY)
    return jnp.sum(jnp.minimum(0.0, dist / data["d"] - 1.0) ** 2) / (2.0 * data["n"])


# -- end match ---------------------------------------------------------------------------------------------------

def _prep_end_match(ctx, args):
    index = int(args["index"])
    if not -ctx.M <= index < ctx.M:
        raise InvalidInputError(f"end_match.index: {index} out of range for M={ctx.M}")
    index %= ctx.M
    if args["target"] is not None:
        target = _points("end_match.target", args["target"], f"({ctx.N}, 3)")
        if target.shape[0] != ctx.N:
            raise InvalidInputError(f"end_match.target: expected {ctx.N} points, received {target.shape[0]}")
        mode, A, b = "fixed", np.eye(3), np.zeros(3)
    else:
        # the image of the first cross-section under the symmetry steps that reach ``index``
        target = None
        mode = "first"
        A, b = np.eye(3), np.zeros(3)
        sym, Mp = ctx.symmetry, ctx.piece_edges
        if sym is not None and sym.kind == "rotation" and Mp and index % Mp == 0:
            p = index // Mp
            A = sym.rotation_matrix(p)
            c = np.asarray(sym.center)
            b = c - A @ c
    shift = int(args["shift"])
    return {"index": index, "perm": np.roll(np.arange(ctx.N), -shift), "mode": mode,
            "target": None if target is None else np.asarray(target), "A": np.asarray(A), "b": np.asarray(b),
            "D2": ctx.D**2}


def _eval_end_match(state, data, dyn):
    """sum_i |target_i+shift - G[index, i]|^2 / (2 N D^2): eq. (7)'s form at a chosen cross-section."""
    V = state["V"]
    target = data["target"] if data["mode"] == "fixed" else V[0] @ data["A"].T + data["b"]
    N = V.shape[1]
    return jnp.sum((target[data["perm"]] - V[data["index"]]) ** 2) / (2.0 * N * data["D2"])


_MASK = ArgInfo("list[int] | null", None, False, "directrix vertex indices to fit (default: all)")

TERMS: dict[str, TermInfo] = {
    "target_fit": TermInfo(
        "target_fit", "eq. (5)", "symmetric squared chamfer distance of the directrix to a target curve, over 2 B^2",
        {"target": ArgInfo("list[[x, y, z]] | null", None, False, "target points (default: the initial directrix)"),
         "mask": _MASK}, _prep_target, _eval_target, _host_target, "X"),
    "pointwise_fit": TermInfo(
        "pointwise_fit", "eq. (5), pointwise", "mean squared distance of each directrix vertex to its target / 2 B^2",
        {"target": ArgInfo("list[[x, y, z]] | null", None, False, "M target points (default: the initial directrix)"),
         "mask": _MASK}, _prep_pointwise, _eval_pointwise),
    "closure": TermInfo(
        "closure", "eq. (6)", "chamfer distance of the last cross-section to the first: closure up to cyclic shift",
        {}, _prep_closure, _eval_closure),
    "closure_exact": TermInfo(
        "closure_exact", "eq. (7)", "last cross-section vertex i meets first vertex i + shift (defect 2 pi shift / N)",
        {"shift": ArgInfo("int", 0, False, "cyclic shift k; 0 closes every gluing curve on itself")},
        _prep_closure_exact, _eval_closure_exact),
    "gluing_edges": TermInfo(
        "gluing_edges", "eq. (8)", "penalizes gluing edges shorter than l_min or running against the directrix",
        {"l_min": ArgInfo("float", 0.1, False, "minimal signed gluing-edge length relative to the directrix edge")},
        _prep_gluing, _eval_gluing),
    "normal_smoothness": TermInfo(
        "normal_smoothness", "eq. (10)", "squared second differences of the unit plane normals along the directrix",
        {}, _prep_none, _eval_normal_smooth),
    "apex_smoothness": TermInfo(
        "apex_smoothness", "eq. (13)", "squared second differences of the apex-locating values", {}, _prep_none,
        _eval_apex_smooth),
    "unit_normals": TermInfo(
        "unit_normals", "section 4.4.1", "keeps the free plane-normal vectors near unit length: mean (|P|^2 - 1)^2",
        {}, _prep_none, _eval_unit),
    "diameter": TermInfo(
        "diameter", "eq. (12)", "cross-section diameter (projected on the bisecting plane) to a target, relative",
        {"target": ArgInfo("float | list[float] | null", None, False,
                           "one target or one per directrix vertex (default: the initial first cross-section's)")},
        _prep_diameter, _eval_diameter),
    "surface": TermInfo(
        "surface", "eq. (15)", "squared distance of chosen gluing curves to a triangle mesh, over 2 D^2",
        {"mesh": ArgInfo("path | null", None, False, "triangle mesh file (OBJ, PLY, ...)"),
         "vertices": ArgInfo("list[[x, y, z]] | null", None, False, "mesh vertices, instead of a file"),
         "faces": ArgInfo("list[[i, j, k]] | null", None, False, "mesh triangles, instead of a file"),
         "curves": ArgInfo("list[int]", [0, 1], False, "gluing curves attracted (strip i: curves i and i + 1)")},
        _prep_surface, _eval_surface, _host_surface),
    "orientation": TermInfo(
        "orientation", "eq. (16)", "aligns the normals of chosen quads of a strip with fixed directions",
        {"strip": ArgInfo("int", 0, False, "strip index"),
         "quads": ArgInfo("list[int]", None, True, "quad indices j along the strip"),
         "directions": ArgInfo("[x, y, z] | list[[x, y, z]]", None, True, "one target direction or one per quad")},
        _prep_orientation, _eval_orientation),
    "tangency": TermInfo(
        "tangency", "eq. (16), Fig. 16", "makes two quads of the tube tangent (normals opposite, or equal)",
        {"quad_a": ArgInfo("[strip, j]", None, True, "first quad"),
         "quad_b": ArgInfo("[strip, j]", None, True, "second quad"),
         "opposite": ArgInfo("bool", True, False, "outward normals face each other (two parts touching)")},
        _prep_tangency, _eval_tangency),
    "quad_distance": TermInfo(
        "quad_distance", "Fig. 16", "signed centroid distance of two quads (sign from quad a's normal) to a minimum",
        {"quad_a": ArgInfo("[strip, j]", None, True, "first quad (its normal signs the distance)"),
         "quad_b": ArgInfo("[strip, j]", None, True, "second quad"),
         "distance": ArgInfo("float", None, True, "desired separation (a length)"),
         "one_sided": ArgInfo("bool", True, False, "penalize only separations below the distance")},
        _prep_quad_distance, _eval_quad_distance),
    "self_repulsion": TermInfo(
        "self_repulsion", "Fig. 16", "directrix points far apart along the curve stay at least a distance apart",
        {"distance": ArgInfo("float", None, True, "minimal separation d (a length)"),
         "gap": ArgInfo("int | null", None, False,
                        "pairs more than this many vertices apart (default: arc length > pi d)")},
        _prep_repulsion, _eval_repulsion),
    "end_match": TermInfo(
        "end_match", "eq. (7) form", "a chosen cross-section matches prescribed points or the symmetric image of the "
        "first", {"index": ArgInfo("int", -1, False, "directrix vertex of the matched cross-section"),
                  "target": ArgInfo("list[[x, y, z]] | null", None, False,
                                    "N target points (default: the first cross-section, rotated by the symmetry "
                                    "when index ends a piece)"),
                  "shift": ArgInfo("int", 0, False, "vertex i meets target vertex i + shift")},
        _prep_end_match, _eval_end_match),
}
