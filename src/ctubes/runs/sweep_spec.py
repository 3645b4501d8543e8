"""What a sweep varies: grids, random samples and a bisection, from the command line or a ``[sweep]`` table.

Every key is a design key path, the same as ``ctubes run --set KEY.PATH=VALUE``. A sweep is a
list of *points*; a point maps key paths to values and becomes one design (``--set`` overrides).

>>> spec = SweepSpec(grid={"generatrix.sides": [3, 4], "generatrix.circumradius": [0.2, 0.3]})
>>> [p["generatrix.sides"] for p in points(spec)]
[3, 3, 4, 4]
>>> point_id({"generatrix.sides": 4, "generatrix.circumradius": 0.2})
'sides=4_circumradius=0.2'
"""

from __future__ import annotations

import hashlib
import itertools
import re
import tomllib
from dataclasses import dataclass, field

import numpy as np

from ctubes.errors import InvalidInputError

__all__ = ["Bisection", "SweepSpec", "override_strings", "parse_bisect", "parse_grid", "parse_random",
           "parse_until", "point_id", "points", "spec_from_table"]


@dataclass(frozen=True)
class Bisection:
    """Find where ``metric`` crosses ``value`` for ``key`` in ``[lo, hi]``, to ``tol`` in ``key``."""

    key: str
    lo: float
    hi: float
    metric: str
    value: float = 0.0
    tol: float = 1e-6
    max_runs: int = 40


@dataclass(frozen=True)
class SweepSpec:
    """The points of a sweep.

    Attributes
    ----------
    grid : dict of str to list
        Key path -> values; the sweep takes the Cartesian product, first key slowest.
    random : dict of str to (float, float)
        Key path -> ``(lo, hi)``: ``samples`` uniform draws, crossed with the grid.
    samples : int
        Number of random draws (0 when ``random`` is empty).
    seed : int
        Seed of the random draws, so a sweep (and its ``--resume``) draws the same values.
    bisect : Bisection or None
        A bisection replaces the grid and the random draws.
    """

    grid: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    bisect: Bisection | None = None

    def __post_init__(self):
        for key, values in self.grid.items():
            if not isinstance(values, list | tuple) or not values:
                raise InvalidInputError(f"sweep grid {key!r}: expected a non-empty list of values, got {values!r}")
        for key, bounds in self.random.items():
            if len(bounds) != 2 or not all(_is_number(b) for b in bounds) or not bounds[0] < bounds[1]:
                raise InvalidInputError(f"sweep random {key!r}: expected LO < HI, got {bounds!r}")
        if self.random and self.samples < 1:
            raise InvalidInputError(f"sweep samples: expected at least 1 with random keys, got {self.samples}")
        if self.bisect is not None and (self.grid or self.random):
            raise InvalidInputError("sweep: a bisection cannot be combined with grid or random keys")
        if not (self.grid or self.random or self.bisect):
            raise InvalidInputError("sweep: nothing to vary; give --grid KEY=V1,V2, --random KEY=LO:HI --samples N, "
                                    "--bisect KEY=LO:HI --until METRIC=VALUE or a [sweep] table")

    @property
    def keys(self) -> list[str]:
        """The swept key paths, in column order."""
        return [self.bisect.key] if self.bisect else [*self.grid, *self.random]


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _toml_value(raw: str):
    """A ``--set``-style value: TOML syntax, bare words as strings."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def _split(item: str, flag: str) -> tuple[str, str]:
    key, sep, rest = item.partition("=")
    if not sep or not key.strip() or not rest.strip():
        raise InvalidInputError(f"{flag} {item!r}: expected KEY.PATH=...")
    return key.strip(), rest.strip()


def parse_grid(items) -> dict:
    """``["a.b=1,2,3"]`` -> ``{"a.b": [1, 2, 3]}``; each value in TOML syntax, bare words as strings.

    A value that is one whole TOML array lists the values (``sides=[3, 4]``); list-valued keys are
    written as several arrays (``directrix.offset=[0,0,0],[0,0,1]``).

    >>> parse_grid(["generatrix.sides=3,4", "generatrix.kind=regular", "directrix.K=[12, 18]"])
    {'generatrix.sides': [3, 4], 'generatrix.kind': ['regular'], 'directrix.K': [12, 18]}
    """
    grid: dict = {}
    for item in items or ():
        key, rest = _split(item, "--grid")
        whole = _toml_value(rest)
        if isinstance(whole, list) and whole:
            grid[key] = whole
        else:
            grid[key] = [_toml_value(v.strip()) for v in _split_commas(rest)]
    return grid


def _split_commas(text: str) -> list[str]:
    """Split on commas outside brackets and quotes."""
    parts, depth, quote, cur = [], 0, "", ""
    for c in text:
        if quote:
            quote = "" if c == quote else quote
        elif c in "\"'":
            quote = c
        elif c in "[{":
            depth += 1
        elif c in "]}":
            depth -= 1
        elif c == "," and depth == 0:
            parts.append(cur)
            cur = ""
            continue
        cur += c
    parts.append(cur)
    return [p for p in parts if p.strip()]


def _range(item: str, flag: str) -> tuple[str, float, float]:
    key, rest = _split(item, flag)
    lo, sep, hi = rest.partition(":")
    try:
        lo_f, hi_f = float(lo), float(hi)
    except ValueError:
        raise InvalidInputError(f"{flag} {item!r}: expected KEY.PATH=LO:HI with numbers LO < HI") from None
    if not sep or not lo_f < hi_f:
        raise InvalidInputError(f"{flag} {item!r}: expected KEY.PATH=LO:HI with LO < HI")
    return key, lo_f, hi_f


def parse_random(items) -> dict:
    """``["a.b=0.1:0.3"]`` -> ``{"a.b": (0.1, 0.3)}``."""
    return {key: (lo, hi) for key, lo, hi in (_range(i, "--random") for i in items or ())}


def parse_bisect(item: str) -> tuple[str, float, float]:
    """``"a.b=0.2:0.21"`` -> ``("a.b", 0.2, 0.21)``."""
    return _range(item, "--bisect")


def parse_until(item: str) -> tuple[str, float]:
    """``"defect_angle_deg=0"`` -> ``("defect_angle_deg", 0.0)``."""
    metric, rest = _split(item, "--until")
    try:
        return metric, float(rest)
    except ValueError:
        raise InvalidInputError(f"--until {item!r}: expected METRIC=NUMBER") from None


def _flatten(table: dict, prefix: str = "") -> dict:
    """``{"generatrix": {"sides": [3, 4]}}`` -> ``{"generatrix.sides": [3, 4]}`` (leaves are lists)."""
    out = {}
    for k, v in table.items():
        path = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.update(_flatten(v, path))
        else:
            out[path] = v
    return out


def spec_from_table(table: dict, where: str = "sweep") -> SweepSpec:
    """A :class:`SweepSpec` from a design file's ``[sweep]`` table.

    >>> spec_from_table({"grid": {"generatrix": {"sides": [3, 4]}}}).grid
    {'generatrix.sides': [3, 4]}
    """
    known = {"grid", "random", "samples", "seed", "bisect", "until", "tol", "max_runs"}
    for k in table:
        if k not in known:
            raise InvalidInputError(f"{where}.{k}: unknown key; expected some of {', '.join(sorted(known))}")
    grid = _flatten(table.get("grid", {}))
    random = {k: tuple(v) for k, v in _flatten(table.get("random", {})).items()}
    bisect = None
    if "bisect" in table:
        b = _flatten(table["bisect"])
        until = table.get("until", {})
        if len(b) != 1 or len(until) != 1:
            raise InvalidInputError(f"{where}.bisect: expected one KEY = [LO, HI] and {where}.until one "
                                    f"METRIC = VALUE, got {table['bisect']!r} and {until!r}")
        (key, (lo, hi)), ((metric, value),) = next(iter(b.items())), until.items()
        bisect = Bisection(key, float(lo), float(hi), metric, float(value), float(table.get("tol", 1e-6)),
                           int(table.get("max_runs", 40)))
    return SweepSpec(grid=grid, random=random, samples=int(table.get("samples", 0)), seed=int(table.get("seed", 0)),
                     bisect=bisect)


def points(spec: SweepSpec) -> list[dict]:
    """Every point of a grid / random sweep: the grid's product crossed with ``samples`` seeded draws."""
    grid_points = [dict(zip(spec.grid, combo, strict=True)) for combo in itertools.product(*spec.grid.values())]
    if not spec.random:
        return grid_points
    rng = np.random.default_rng(spec.seed)
    draws = [{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in spec.random.items()} for _ in range(spec.samples)]
    return [{**g, **d} for g in grid_points for d in draws]


def _format(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return f'"{v}"'
    return str(v).replace(" ", "")


def override_strings(point: dict) -> list[str]:
    """The ``--set`` strings of a point.

    >>> override_strings({"generatrix.sides": 4, "generatrix.kind": "regular"})
    ['generatrix.sides=4', 'generatrix.kind="regular"']
    """
    return [f"{k}={_format(v)}" for k, v in point.items()]


def point_id(point: dict) -> str:
    """A folder name made of the point's values: stable, so ``--resume`` finds the same folders."""
    last = [k.rsplit(".", 1)[-1] for k in point]
    names = last if len(set(last)) == len(last) else list(point)
    text = "_".join(f"{n}={_format(v).strip(chr(34))}" for n, v in zip(names, point.values(), strict=True))
    text = re.sub(r"[^A-Za-z0-9._=+-]", "-", text) or "design"
    if len(text) > 80:
        text = text[:70] + "-" + hashlib.sha1(text.encode()).hexdigest()[:8]
    return text
