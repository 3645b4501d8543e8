"""The objective of Algorithm 2 as one jitted map from the free-variable vector to (value, gradient).

:class:`Problem` is built once per stage: it fixes which entries are free, the
symmetry's change of variables (static index arrays and matrices), the terms'
static data, and compiles ``x -> (J, dJ/dx, term values)``. Frozen entries and
non-free variables are constants inside the compiled function.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from ctubes.core.construction import construct_jax
from ctubes.core.generatrix import place_generatrix, place_generatrix_jax
from ctubes.core.mtube import bisector_normals_jax
from ctubes.core.spline import sampling_matrix
from ctubes.errors import InvalidInputError
from ctubes.optimize.exported import load_or_export
from ctubes.optimize.params import TubeParams
from ctubes.optimize.stage import Stage
from ctubes.optimize.symmetry import (
    APEX_INVERSE,
    APEX_ONE,
    Expansion,
    apex_expansion,
    check_symmetric_start,
    control_point_expansion,
    normal_expansion,
    resolve,
)
from ctubes.optimize.terms import TERMS

__all__ = ["Problem", "SCAN_UNROLL"]


@dataclass(frozen=True)
class _Block:
    name: str
    expansion: Expansion | None  # None for theta and scale
    kind: str  # point, vector, scalar, angle
    base0: np.ndarray
    free: np.ndarray  # flat indices into base0 that are free
    offset: int

    @property
    def size(self) -> int:
        return int(self.free.size)


def _put(value):
    """float64 numpy to device without the per-shape compilation ``jnp.asarray`` costs the first time."""
    return jax.device_put(np.asarray(value, dtype=float))


#: Unrolling of the construction's scan: 1 (none) keeps the loop body small, which XLA CPU runs several times
#: faster than an unrolled one (Fig. 9 (1), sweep forward at M = 10000: 0.5 ms against 3-4 ms with 2 or 4).
SCAN_UNROLL = 1

_EXECUTABLES: OrderedDict = OrderedDict()
_EXECUTABLES_LOCK = threading.Lock()
_MAX_EXECUTABLES = 32


def _freeze(v):
    """Hashable form of static data (arrays by value)."""
    if isinstance(v, np.ndarray):
        return ("array", v.dtype.str, v.shape, v.tobytes())
    if isinstance(v, dict):
        return tuple(sorted((k, _freeze(x)) for k, x in v.items()))
    if isinstance(v, list | tuple):
        return tuple(_freeze(x) for x in v)
    return v


class _Context(SimpleNamespace):
    """What the terms' ``prepare`` may read; the placed generatrix ``G0`` is computed on first use."""

    @property
    def G0(self) -> np.ndarray:
        if not hasattr(self, "_G0"):
            self._G0 = place_generatrix(self.X0, self.params.profile, self.theta0, self.scale0,
                                        plane_normals=self.P0)
        return self._G0


def _bisectors_numpy(X: np.ndarray, closed: bool) -> np.ndarray:
    """numpy twin of :func:`ctubes.core.mtube.bisector_normals_jax` (no JAX dispatch while a problem is built)."""
    E = np.diff(X, axis=0)
    T = E / np.linalg.norm(E, axis=1, keepdims=True)
    ends = (T[-1] + T[0],) * 2 if closed else (T[0], T[-1])
    P = np.vstack([ends[0], T[:-1] + T[1:], ends[1]])
    return P / np.linalg.norm(P, axis=1, keepdims=True)


def _split(data: dict) -> tuple[dict, dict]:
    """Term data: arrays and floats become arguments of the compiled function (so the persistent cache hits
    across designs with other numbers, and no M-sized constant is baked into the program, whose compile
    time would grow with M); ints, bools and strings stay static; ``_`` keys are host-only."""
    static, dynamic = {}, {}
    for k, v in data.items():
        if k.startswith("_"):
            continue
        if isinstance(v, bool | int | str | type(None)):
            static[k] = v
        elif isinstance(v, np.ndarray) and v.dtype.kind in "iub":
            dynamic[k] = jax.device_put(v)
        else:
            dynamic[k] = _put(v)
    return static, dynamic


def _expand(e: Expansion, base, kind: str):
    b = base[e.src]
    if kind == "scalar":
        modes = e.modes
        if modes is not None and (modes != 0).any():
            b = jnp.where(modes == APEX_INVERSE, 1.0 / b, jnp.where(modes == APEX_ONE, 1.0, b))
        return b
    if e.mats is None:
        return b
    mats = jnp.asarray(e.mats)
    if b.ndim == 2:
        out = jnp.einsum("fab,fb->fa", mats, b)
    else:
        out = jnp.einsum("fab,fnb->fna", mats, b)
    if e.offsets is not None and np.any(e.offsets):
        out = out + (e.offsets if out.ndim == 2 else e.offsets[:, None, :])
    return out


def _block(name: str, expansion, kind: str, full0, freeze: dict, offset: int) -> _Block:
    """The free values of one variable: its fundamental piece (``expansion``) minus the frozen entries."""
    if expansion is None:
        base0 = np.asarray([full0], dtype=float)
        mask = np.full(1, not freeze.get(name))
    else:
        base0 = np.asarray(full0, dtype=float)[expansion.rep].copy()
        mask = np.ones(base0.shape, dtype=bool)
        for item in freeze.get(name, []):
            # a full-array row freezes its fundamental-piece source; [row, ...] one entry of it
            row, rest = (item, ()) if isinstance(item, int) else (item[0], tuple(item[1:]))
            try:
                mask[(expansion.base_row(row),) + rest] = False
            except IndexError:
                raise InvalidInputError(f"freeze.{name}: entry {item!r} is out of range for shape "
                                        f"{np.shape(full0)}") from None
    return _Block(name, expansion, kind, base0, np.flatnonzero(mask.reshape(-1)), offset)


class Problem:
    """A compiled optimization problem for one stage.

    Parameters
    ----------
    params : TubeParams
        Initial values (also the values of everything not free).
    stage : Stage

    Attributes
    ----------
    x0 : (n,) float array
        Initial free-variable vector.
    term_names : list of str
    weights : (T,) float array
    symmetry : Symmetry or None
        The stage's symmetry, its rotation sense matched to the initial control points.
    """

    def __init__(self, params: TubeParams, stage: Stage):
        if not isinstance(params, TubeParams):
            raise InvalidInputError(f"params: expected TubeParams, received {type(params).__name__}")
        self.params = params
        self.stage = stage
        self.M, self.N, self.K = params.M, params.N, params.K
        self.closed = params.closed
        self.symmetry, mismatch = resolve(stage.symmetry, params.control_points, params.closed)
        sym = self.symmetry
        self.S = np.asarray(sampling_matrix(self.K, self.M, self.closed))
        self.profile = _put(params.profile)
        free = set(stage.variables)
        if sym is not None and "control_points" in free:
            check_symmetric_start(sym, mismatch)
        if sym is not None and "control_points" not in free:
            if mismatch > 1e-9:
                raise InvalidInputError(
                    f"symmetry: the directrix is not {sym.kind}-symmetric (control points off their images by "
                    f"{mismatch:.2e} of the bounding-box diagonal) and the stage keeps it fixed; free the "
                    "control points or remove the symmetry")
        blocks, a0 = self._variables(params, stage, free)
        self.blocks = blocks
        self.size = sum(b.size for b in blocks)
        if self.size == 0:
            raise InvalidInputError(f"stage {stage.name!r}: every entry of the free variables is frozen")
        self.x0 = np.concatenate([b.base0.reshape(-1)[b.free] for b in blocks])
        self._prepare_terms(params, stage, a0)
        self._compiled = None
        self._forward = None
        self._main = None
        self.compile_s = 0.0

    def _variables(self, params: TubeParams, stage: Stage, free: set) -> tuple[list, np.ndarray]:
        """The blocks of free values (one per free variable, in x order) and the initial apex ``(M,)``.

        Also fixes how plane normals are made (``_P_mode``: bisecting planes, fixed or free).
        """
        sym = self.symmetry
        X0 = np.asarray(sampling_matrix(self.K, self.M, self.closed) @ params.control_points)
        blocks = []

        def add(name, expansion, kind, full0):
            blocks.append(_block(name, expansion, kind, full0, stage.freeze, sum(b.size for b in blocks)))

        self._P_mode = "bisector"
        if "control_points" in free:
            add("control_points", control_point_expansion(sym, self.K, self.closed), "point", params.control_points)
        if params.plane_normals is not None or "plane_normals" in free:
            P0 = params.plane_normals if params.plane_normals is not None else \
                _bisectors_numpy(X0, self.closed)
            self._P_mode = "free" if "plane_normals" in free else "fixed"
            self._P_fixed = _put(P0)
            if "plane_normals" in free:
                add("plane_normals", normal_expansion(sym, self.M, self.closed), "vector", P0)
        a0 = params.apex if params.apex is not None else np.ones(self.M)
        if "apex" in free:
            add("apex", apex_expansion(sym, self.M, self.closed), "scalar", a0)
        for name in ("theta", "scale"):
            if name in free:
                add(name, None, "angle", getattr(params, name))
        return blocks, a0

    def _prepare_terms(self, params: TubeParams, stage: Stage, a0) -> None:
        """The terms' static data, from the initial tube, and the constants the compiled objective closes over."""
        sym = self.symmetry
        prof2 = np.asarray(params.profile)[:, :2]
        self.D = float(np.linalg.norm(prof2.max(axis=0) - prof2.min(axis=0)) * abs(params.scale))
        Q0, P0, _, theta0, scale0 = self._full_numpy()
        X0s = np.asarray(sampling_matrix(self.K, self.M, self.closed) @ Q0)
        if P0 is None:
            P0 = _bisectors_numpy(X0s, self.closed)
        P0 = P0 / np.linalg.norm(P0, axis=-1, keepdims=True)
        self.piece_edges = (self.M - 1) // sym.order if sym is not None and sym.kind == "rotation" else None
        ctx = _Context(params=params, X0=X0s, P0=P0, theta0=theta0, scale0=scale0, D=self.D,
                       symmetry=sym, piece_edges=self.piece_edges, M=self.M, N=self.N, closed=self.closed,
                       closed_generatrix=params.closed_generatrix)
        self.terms = stage.all_terms()
        self.term_names = [t.name for t in self.terms]
        self.weights = np.array([t.weight for t in self.terms])
        self._data = [TERMS[t.name].prepare(ctx, t.resolved_args()) for t in self.terms]
        split = [_split(d) for d in self._data]
        self._static = [a for a, _ in split]
        self.consts = {
            "S": _put(self.S),
            "base0": [_put(b.base0) for b in self.blocks],
            "Q": _put(params.control_points),
            "P": self._P_fixed if self._P_mode == "fixed" else _put(0.0),
            "a": _put(a0),
            "theta": _put(params.theta),
            "scale": _put(params.scale),
            "profile": _put(params.profile),
            "weights": _put(self.weights),
            "terms": [b for _, b in split],
        }
        self._host = [(k, TERMS[t.name].host, TERMS[t.name].host_needs) for k, t in enumerate(self.terms)
                      if TERMS[t.name].host is not None and self._data[k].get("_host", True)]

    # -- the map from x to the tube -----------------------------------------------------------------------------
    def _full_numpy(self, x=None):
        """Full arrays (numpy, symmetrized) for ``x``, by default the initial values."""
        Q, P, a = self.params.control_points, None, self.params.apex
        if self._P_mode == "fixed":
            P = np.asarray(self._P_fixed)
        theta, scale = self.params.theta, self.params.scale
        for b in self.blocks:
            base = b.base0
            if x is not None and b.free.size:
                flat = base.reshape(-1).copy()
                flat[b.free] = np.asarray(x[b.offset:b.offset + b.size])
                base = flat.reshape(base.shape)
            if b.expansion is None:
                if b.name == "theta":
                    theta = float(base[0])
                else:
                    scale = float(base[0])
                continue
            full = b.expansion.apply_numpy(base)
            if b.name == "control_points":
                Q = full
            elif b.name == "plane_normals":
                P = full
            else:
                a = full
        return Q, P, a, theta, scale

    def full_arrays(self, x, consts=None):
        """Full ``Q, P_raw (or None), a, theta, scale`` from the free vector (JAX)."""
        c = self.consts if consts is None else consts
        Q, P, a = c["Q"], None, c["a"]
        if self._P_mode == "fixed":
            P = c["P"]
        theta, scale = c["theta"], c["scale"]
        for b, base in zip(self.blocks, c["base0"], strict=True):
            if b.free.size:
                base = base.reshape(-1).at[b.free].set(x[b.offset:b.offset + b.size]).reshape(b.base0.shape)
            if b.expansion is None:
                value = base[0]
                if b.name == "theta":
                    theta = value
                else:
                    scale = value
                continue
            full = _expand(b.expansion, base, b.kind)
            if b.name == "control_points":
                Q = full
            elif b.name == "plane_normals":
                P = full
            else:
                a = full
        return Q, P, a, theta, scale

    def state(self, x, consts=None):
        """Every array the terms see (JAX): ``Q, X, P_raw, P, a, theta, scale, G0, V``."""
        c = self.consts if consts is None else consts
        Q, P_raw, a, theta, scale = self.full_arrays(x, c)
        X = c["S"] @ Q
        if P_raw is None:
            P_raw = bisector_normals_jax(X, self.closed)
        P = P_raw / jnp.linalg.norm(P_raw, axis=-1, keepdims=True)
        G0 = place_generatrix_jax(X, c["profile"], theta, scale, P[0])
        V = construct_jax(X, G0, P, a, unroll=SCAN_UNROLL)
        return {"Q": Q, "X": X, "P_raw": P_raw, "P": P, "a": a, "theta": theta, "scale": scale, "G0": G0, "V": V}

    def term_values(self, x, dyn=(), consts=None, only=None):
        """(T,) unweighted term values (JAX); ``only``: the indices of the terms to evaluate (default all)."""
        c = self.consts if consts is None else consts
        st = self.state(x, c)
        dyn = dict(zip((k for k, _, _ in self._host), dyn, strict=True)) if dyn else {}
        out = []
        for k, (t, static, data) in enumerate(zip(self.terms, self._static, c["terms"], strict=True)):
            if only is None or k in only:
                out.append(TERMS[t.name].evaluate(st, {**static, **data}, dyn.get(k)))
        return jnp.stack(out)

    def objective(self, x, consts, dyn=(), only=None):
        """``(J, term values)``: J is the weighted sum (of the terms ``only``, by default all)."""
        values = self.term_values(x, dyn, consts, only)
        weights = consts["weights"] if only is None else consts["weights"][np.asarray(only)]
        return jnp.dot(weights, values), values

    # -- compiled evaluation ---------------------------------------------------------------------------------
    def structure_key(self) -> tuple:
        """Everything the compiled function depends on besides its arguments: equal keys share an executable."""
        blocks = tuple((b.name, b.kind, _freeze(b.free), b.base0.shape,
                        None if b.expansion is None else _freeze(vars(b.expansion))) for b in self.blocks)
        shapes = jax.tree_util.tree_map(lambda a: (a.shape, str(a.dtype)), self.consts)
        return (self.K, self.M, self.N, self.closed, self._P_mode, blocks, tuple(self.term_names),
                _freeze(self._static), tuple((k, n) for k, _, n in self._host), _freeze(shapes))

    def compile(self) -> float:
        """Compile the value-and-gradient (once); returns the seconds it took.

        Executables are shared in-process between problems of the same structure (same shapes,
        frozen entries, symmetry and terms, other numbers), so re-running a stage with new values
        costs no tracing; across processes the exported program (:mod:`ctubes.optimize.exported`) saves
        tracing and lowering, and the persistent compilation cache XLA's part.
        """
        if self._compiled is None:
            t0 = time.perf_counter()
            key = self.structure_key()
            with _EXECUTABLES_LOCK:
                hit = _EXECUTABLES.get(key)
                if hit is not None:
                    _EXECUTABLES.move_to_end(key)
            if hit is None:
                hit = self._compile_new(key)
                with _EXECUTABLES_LOCK:
                    _EXECUTABLES[key] = hit
                    while len(_EXECUTABLES) > _MAX_EXECUTABLES:
                        _EXECUTABLES.popitem(last=False)
            self._compiled, self._forward, self._main = hit
            self.compile_s = time.perf_counter() - t0
        return self.compile_s

    def _split_terms(self) -> tuple[tuple, tuple] | None:
        """``(host terms, other terms)`` when the objective is evaluated in two programs, else None.

        With host hooks that read only the directrix (the target fit's k-d trees at large M), the terms
        that need no host data go to a program dispatched first: XLA runs it (the sweep and its adjoint)
        while the host finds the closest points, and the host terms' program follows (Fig. 9 (1) at
        M = 10000: the two overlap on two cores). A hook that reads the vertices needs the sweep first.
        """
        host = tuple(k for k, _, _ in self._host)
        rest = tuple(k for k in range(len(self.terms)) if k not in host)
        if not host or not rest or any(n == "V" for _, _, n in self._host):
            return None
        return host, rest

    def _compile_new(self, key: tuple) -> tuple:
        """Export (or load) and run once the programs of this structure: ``(compiled, forward, main)``."""

        def flat(only):
            def fn(x, consts, dyn):
                # one output array: a single device-to-host copy per evaluation
                (J, values), g = jax.value_and_grad(self.objective, has_aux=True)(x, consts, dyn, only)
                return jnp.concatenate([J[None], values, g])
            return fn

        forward = main = None
        if any(n == "V" for _, _, n in self._host):
            forward = load_or_export(key + ("forward",), self._host_arrays, self.x0, self.consts)
        self._forward = forward
        split = self._split_terms()
        dyn = self.host_data(self.x0)
        if split is None:
            compiled = load_or_export(key, flat(None), self.x0, self.consts, dyn)
        else:
            host, rest = split
            compiled = load_or_export(key + ("host terms",), flat(host), self.x0, self.consts, dyn)
            main = (load_or_export(key + ("other terms",), flat(rest), self.x0, self.consts, ()), host, rest)
            main[0](self.x0, self.consts, ()).block_until_ready()
        compiled(self.x0, self.consts, dyn).block_until_ready()  # compile (or load), run once
        return compiled, forward, main

    def _host_arrays(self, x, consts) -> dict:
        """The gluing-curve vertices and directrix the host hooks read (JAX)."""
        st = self.state(x, consts)
        return {"X": st["X"], "V": st["V"]}

    def host_data(self, x) -> tuple:
        """Outside-jit data for the current iterate (closest triangles, closest target points)."""
        if not self._host:
            return ()
        x = np.asarray(x, dtype=float)
        if any(n == "V" for _, _, n in self._host):
            forward = self._forward if self._forward is not None else jax.jit(self._host_arrays)
            arrays = {k: np.asarray(v) for k, v in forward(x, self.consts).items()}
        else:
            # the directrix alone: one small matrix product here costs less than a second dispatch
            arrays = {"X": self.S @ self._full_numpy(x)[0]}
        return tuple(jax.device_put(h(arrays[n], self._data[k])) for k, h, n in self._host)

    def value_and_grad(self, x):
        """``(J, grad (n,), term values (T,))`` as numpy, from the compiled function."""
        self.compile()
        x = np.asarray(x, dtype=float)
        T = len(self.terms)
        if self._main is None:
            out = np.asarray(self._compiled(x, self.consts, self.host_data(x)))
            return float(out[0]), out[1 + T:], out[1:1 + T]
        main, host, rest = self._main
        pending = main(x, self.consts, ())  # asynchronous: runs while the host computes its data
        second = np.asarray(self._compiled(x, self.consts, self.host_data(x)))
        first = np.asarray(pending)
        values = np.empty(T)
        values[list(rest)] = first[1:1 + len(rest)]
        values[list(host)] = second[1:1 + len(host)]
        return float(first[0] + second[0]), first[1 + len(rest):] + second[1 + len(host):], values

    def values(self, x) -> dict:
        """Term values by name at ``x`` (a term used twice gets ``name#2``)."""
        _, _, v = self.value_and_grad(x)
        return self.name_values(v)

    def name_values(self, values) -> dict:
        out = {}
        for name, v in zip(self.term_names, values, strict=True):
            key, k = name, 2
            while key in out:
                key, k = f"{name}#{k}", k + 1
            out[key] = float(v)
        return out

    # -- back to parameters -----------------------------------------------------------------------------------
    def params_from(self, x) -> TubeParams:
        """TubeParams holding the full arrays for ``x``."""
        Q, P, a, theta, scale = self._full_numpy(np.asarray(x, dtype=float))
        plane_normals = P if self._P_mode != "bisector" else None
        return self.params.replace(control_points=np.array(Q), plane_normals=None if plane_normals is None else
                                   np.array(plane_normals), apex=None if a is None else np.array(a),
                                   theta=float(theta), scale=float(scale))
