"""The typed design model: one immutable :class:`Design` that the TOML loader builds and Save writes.

Each section of a design file is a small frozen dataclass whose field names are the
schema's keys (``ctubes.design.schema.SCHEMA``), so the model, the validator and
``docs/design-files.md`` cannot disagree (a test compares them). Arrays are nested
tuples and free tables (curve parameters, term arguments, ``freeze``, ``[state]``)
read-only mappings, so a Design is immutable and ``==`` compares values: a design
written with :meth:`Design.to_toml` and read back is equal to the original.

>>> from ctubes.design import load_design
>>> d = load_design("trefoil-lamp")
>>> d.directrix.curve, d.directrix.K, d.generatrix.sides, d.stages[0].variables
('trefoil', 18, 3, ('control_points',))
>>> d.replace_stage(0, max_iterations=7).stages[0].max_iterations
7
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ctubes.design.lock import toml_dumps
from ctubes.design.schema import REQUIRED, SCHEMA, Key

__all__ = [
    "ConeNet",
    "Design",
    "DesignInfo",
    "Directrix",
    "Fabrication",
    "Folding",
    "Generatrix",
    "SecondDirectrix",
    "Smooth",
    "StageSpec",
    "SymmetrySpec",
    "TermSpec",
    "TubeInit",
    "Units",
    "freeze",
    "thaw",
]


def freeze(value):
    """Lists become tuples and dicts read-only mappings, recursively (values compare equal after a round trip).

    >>> freeze({"a": [1, [2.0]]})["a"]
    (1, (2.0,))
    """
    if isinstance(value, dict | MappingProxyType):
        return MappingProxyType({k: freeze(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(freeze(v) for v in value)
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return freeze(value.tolist())
    return value


def thaw(value):
    """The inverse of :func:`freeze`: plain dicts and lists (what TOML and JSON take).

    >>> thaw(freeze({"a": [1, [2.0]]}))
    {'a': [1, [2.0]]}
    """
    if isinstance(value, dict | MappingProxyType):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [thaw(v) for v in value]
    return value


class _Section:
    """Shared conversion of a section to and from its TOML table (field names are the table's keys)."""

    @classmethod
    def from_table(cls, table: dict):
        return cls(**{f.name: freeze(table[f.name]) for f in dataclasses.fields(cls)})

    def to_table(self) -> dict:
        return {f.name: thaw(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def __getitem__(self, key: str):
        """Read-only dict access (``stage["variables"]``), kept while callers move to attributes."""
        if key not in {f.name for f in dataclasses.fields(self)}:
            raise KeyError(key)
        return getattr(self, key)

    def get(self, key: str, default=None):
        try:
            return self[key]
        except KeyError:
            return default


@dataclass(frozen=True)
class DesignInfo(_Section):
    """``[design]``: what the design is (``name`` is filled with the file's stem when empty)."""

    name: str = ""
    title: str = ""
    figure: str = ""
    description: str = ""


@dataclass(frozen=True)
class Directrix(_Section):
    """``[directrix]``: exactly one of ``curve`` (with ``params``), ``points`` ((P, 3) tuples) or ``file``."""

    curve: str = ""
    params: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))
    points: tuple | None = None
    file: str = ""
    closed: bool = False
    K: int = 18
    M: int = 199
    scale: float = 1.0
    offset: tuple = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Generatrix(_Section):
    """``[generatrix]``: a regular polygon, 2D/3D profile points, or a line-network graph (Fig. 20)."""

    kind: str = "regular"
    sides: int = 3
    circumradius: float = 0.3
    phase: float = 0.0
    points: tuple | None = None
    edges: tuple | None = None
    preset: str = ""
    outer: float = 0.3
    inner: float = 0.18
    supports: str = "radial"
    closed: bool = True
    theta: float = 0.0
    scale: float = 1.0


@dataclass(frozen=True)
class TubeInit(_Section):
    """``[tube]``: the initial construction planes and apex function."""

    plane_normals: str = "bisector"
    apex: float = 1.0


@dataclass(frozen=True)
class SymmetrySpec(_Section):
    """``[symmetry]``: rotation of ``order`` about ``axis`` through ``center``, or mirror in a plane.

    ``step``: the rotation's turn per index shift K/n, in units of 360/n degrees (0: found from the curve).
    """

    kind: str = "rotation"
    order: int = 2
    step: int = 0
    axis: tuple = (0.0, 0.0, 1.0)
    center: tuple = (0.0, 0.0, 0.0)
    plane_normal: tuple = (1.0, 0.0, 0.0)


@dataclass(frozen=True)
class Units(_Section):
    """``[units]``: the physical size of the built object."""

    length: str = "mm"
    scale: float = 0.0
    target_length: float = 0.0
    tube_radius: float = 0.0


@dataclass(frozen=True)
class TermSpec(_Section):
    """One ``[[stages.terms]]`` entry: a term of the registry, its weight and its arguments."""

    name: str
    weight: float = 1.0
    args: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class StageSpec(_Section):
    """One ``[[stages]]`` entry: the variables it frees, its terms and the solver's limits."""

    name: str = ""
    variables: tuple = ()
    freeze: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))
    terms: tuple = ()
    symmetry: bool = True
    max_iterations: int = 500
    gtol: float = 1e-5
    ftol: float = 1e-10

    @classmethod
    def from_table(cls, table: dict) -> StageSpec:
        spec = super().from_table({**table, "terms": []})
        return dataclasses.replace(spec, terms=tuple(TermSpec.from_table(t) for t in table["terms"]))

    def to_table(self) -> dict:
        return {**super().to_table(), "terms": [t.to_table() for t in self.terms]}

    def weights(self) -> dict:
        """``{term name: weight}``."""
        return {t.name: t.weight for t in self.terms}


@dataclass(frozen=True)
class Fabrication:
    """``[fabrication]``: ``enabled`` and every other key, a field of ``FabricationOptions`` (``options``)."""

    enabled: bool = True
    options: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))

    @classmethod
    def from_table(cls, table: dict) -> Fabrication:
        return cls(enabled=bool(table["enabled"]), options=freeze({k: v for k, v in table.items() if k != "enabled"}))

    def to_table(self) -> dict:
        return {"enabled": self.enabled, **thaw(self.options)}


@dataclass(frozen=True)
class Folding(_Section):
    """``[folding]``: the rigid folding motion of Fig. 19."""

    lobes: int = 1
    steps: int = 11
    end: float = 0.0
    frames: int = 4
    gif: bool = True
    size: tuple = (320, 240)


@dataclass(frozen=True)
class Smooth(_Section):
    """``[smooth]``: also solve the smooth C-tube (Appendix B)."""

    rtol: float = 1e-9
    atol: float = 1e-11
    samples: int = 400
    M: int = 0


@dataclass(frozen=True)
class ConeNet(_Section):
    """``[cone_net]``: a double cone-net (Appendix D), apices and signed lengths."""

    apices: tuple
    lengths: tuple


@dataclass(frozen=True)
class SecondDirectrix(_Section):
    """``[second_directrix]``: the same C-tube from a second directrix (Appendix C)."""

    offset: tuple


#: Optional sections: the table name and its dataclass (None when the file has no such table).
OPTIONAL = {"symmetry": SymmetrySpec, "folding": Folding, "smooth": Smooth, "cone_net": ConeNet,
            "second_directrix": SecondDirectrix}
#: Sections every design has.
SECTIONS = {"design": DesignInfo, "directrix": Directrix, "generatrix": Generatrix, "tube": TubeInit,
            "units": Units, "fabrication": Fabrication}


@dataclass(frozen=True)
class Design:
    """A validated design: every table of the file as a typed, immutable section.

    Attributes
    ----------
    name : str
        ``[design] name`` or the file's stem.
    info, directrix, generatrix, tube, units, fabrication
        The sections every design has.
    symmetry, folding, smooth, cone_net, second_directrix
        Optional sections, None when absent.
    stages : tuple of StageSpec
    state : mapping or None
        Final variables of a previous run (``[state]`` of a ``design.lock.toml``): nested tuples.
    source : str
        The path or example name it was read from (used in messages; not compared).
    base_dir : Path
        Folder that relative paths in the design are resolved against (not compared).
    text : str
        The TOML text as read (not compared).
    """

    name: str
    info: DesignInfo
    directrix: Directrix
    generatrix: Generatrix
    tube: TubeInit
    units: Units
    fabrication: Fabrication
    stages: tuple = ()
    symmetry: SymmetrySpec | None = None
    folding: Folding | None = None
    smooth: Smooth | None = None
    cone_net: ConeNet | None = None
    second_directrix: SecondDirectrix | None = None
    state: MappingProxyType | None = None
    source: str = field(default="", compare=False)
    base_dir: Path = field(default=Path("."), compare=False)
    text: str = field(default="", compare=False, repr=False)

    @classmethod
    def from_doc(cls, doc: dict, source: str = "", base_dir: Path = Path("."), text: str = "") -> Design:
        """The Design of a validated document (every default filled in, as ``schema.validate`` returns it)."""
        parts: dict[str, Any] = {"info" if k == "design" else k: c.from_table(doc[k]) for k, c in SECTIONS.items()}
        for key, cls_ in OPTIONAL.items():
            parts[key] = None if doc.get(key) is None else cls_.from_table(doc[key])
        parts["stages"] = tuple(StageSpec.from_table(s) for s in doc["stages"])
        parts["state"] = None if doc.get("state") is None else freeze(doc["state"])
        return cls(name=parts["info"].name, source=source, base_dir=Path(base_dir), text=text, **parts)

    @property
    def doc(self) -> dict:
        """The design as a plain nested dict (a fresh copy), as ``schema.validate`` returns it."""
        out = {k: getattr(self, "info" if k == "design" else k).to_table() for k in SECTIONS}
        for key in OPTIONAL:
            section = getattr(self, key)
            out[key] = None if section is None else section.to_table()
        out["stages"] = [s.to_table() for s in self.stages]
        out["state"] = None if self.state is None else thaw(self.state)
        return out

    def replace(self, **changes) -> Design:
        """A copy with whole sections (or ``state``, ``stages``, ``name``) replaced; ``name`` renames ``info`` too."""
        if "name" in changes:
            changes["info"] = dataclasses.replace(changes.get("info", self.info), name=changes["name"])
        elif "info" in changes:
            changes["name"] = changes["info"].name
        if "stages" in changes:
            changes["stages"] = tuple(changes["stages"])
        if changes.get("state") is not None:
            changes["state"] = freeze(changes["state"])
        return dataclasses.replace(self, **changes)

    def replace_stage(self, index: int, **changes) -> Design:
        """A copy with fields of stage ``index`` changed (``terms`` as TermSpec objects)."""
        stages = list(self.stages)
        stages[index] = dataclasses.replace(stages[index], **changes)
        return self.replace(stages=stages)

    def to_toml(self, header: str = "") -> str:
        """TOML text that :func:`ctubes.design.load_design` reads back to an equal Design.

        Keys equal to the schema's defaults are left out (the loader fills them in again);
        floats are written with ``repr``, which round-trips exactly.
        """
        doc = prune_defaults(self.doc, SCHEMA)
        doc.setdefault("design", {})["name"] = self.name
        return header + toml_dumps(_ordered(doc))


def _ordered(doc: dict) -> dict:
    """The tables in the order a reader expects: header, geometry, stages, then the rest, ``[state]`` last."""
    first = ("design", "directrix", "generatrix", "tube", "symmetry", "units", "stages")
    out = {k: doc[k] for k in first if k in doc}
    out.update({k: v for k, v in doc.items() if k not in out and k != "state"})
    if "state" in doc:
        out["state"] = doc["state"]
    return out


#: Keys written even at their default value, so that a saved file reads as a whole description.
KEEP = frozenset({"directrix.K", "directrix.M", "generatrix.kind", "generatrix.sides", "generatrix.circumradius",
                  "stages.max_iterations", "stages.terms.weight"})


def prune_defaults(table: dict, key: Key, prefix: str = "") -> dict:
    """``table`` without None values and without the entries equal to ``key``'s children's defaults.

    A present optional table stays (maybe empty); required keys and those of :data:`KEEP` always stay.
    """
    children = {c.name: c for c in key.children}
    out = {}
    for name, value in table.items():
        child = children.get(name)
        path = f"{prefix}{name}"
        if value is None:
            continue
        if path in KEEP:
            out[name] = value
        elif child is None or child.kind == "any" or (child.kind == "free-table" and value != child.default):
            out[name] = value
        elif child.kind == "free-table":
            continue
        elif child.kind == "table":
            out[name] = prune_defaults(value, child, path + ".")
        elif child.kind == "tables":
            out[name] = [prune_defaults(v, child, path + ".") for v in value]
            if not out[name] and child.default == []:
                del out[name]
        elif child.default is REQUIRED or value != child.default:
            out[name] = value
    return {k: v for k, v in out.items() if not (isinstance(v, dict) and not v and children.get(k) is not None
                                                 and children[k].default == {})}
