"""Reading a design: TOML text -> validated, typed :class:`ctubes.design.model.Design`, every cross-key rule checked.

>>> d = load_design("trefoil-lamp")
>>> d.name, d.directrix.K, d.directrix.M
('trefoil-lamp', 18, 199)
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from pathlib import Path

import numpy as np

from ctubes.core.curves import CURVES
from ctubes.design import gallery
from ctubes.design.model import Design
from ctubes.design.schema import UNIT_FIELDS, VARIABLES, DesignError, did_you_mean, validate
from ctubes.errors import CTubeError

__all__ = ["apply_overrides", "design_from_dict", "load_design", "parse_toml", "read_source"]


#: Largest design file read (bytes); a design is a few kilobytes, inline points a few hundred.
MAX_FILE_BYTES = 10_000_000


def read_text_file(path: Path, label: str, what: str = "the design file") -> str:
    """The UTF-8 text of a regular file, or a :class:`DesignError` that says what is wrong with it.

    A named pipe or a device is refused before it is opened (reading one would hang), and so are a
    file over :data:`MAX_FILE_BYTES`, UTF-16/32 text, NUL bytes (a binary file) and bytes that are not
    UTF-8. A UTF-8 byte-order mark is dropped.
    """
    import stat

    try:
        info = path.stat()
    except OSError as exc:
        raise DesignError(label, [("", f"could not read {what}: {exc.strerror or exc}")]) from None
    if not stat.S_ISREG(info.st_mode):
        raise DesignError(label, [("", f"{what} is not a regular file (a folder, a pipe or a device)")])
    if info.st_size > MAX_FILE_BYTES:
        raise DesignError(label, [("", f"{what} has {info.st_size} bytes; expected at most {MAX_FILE_BYTES}")])
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DesignError(label, [("", f"could not read {what}: {exc.strerror or exc}")]) from None
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise DesignError(label, [("", f"{what} is UTF-16 or UTF-32 text; expected UTF-8 (save it as UTF-8)")])
    if b"\x00" in data:
        raise DesignError(label, [("", f"{what} holds NUL bytes: a binary file, not TOML text")])
    try:
        return data.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise DesignError(label, [("", f"{what} is not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line}")]
                          ) from None


def read_source(source) -> tuple[str, str, Path, str]:
    """Resolve a path or an example name: ``(text, label, base_dir, stem)``."""
    src = str(source)
    if "\x00" in src:
        raise DesignError(repr(src), [("", "a file name cannot hold a NUL character")])
    path = Path(src).expanduser()
    if path.exists() and not path.is_dir():
        return read_text_file(path, src), src, path.resolve().parent, path.stem.removesuffix(".lock")
    if src in gallery.names():
        return gallery.text(src), src, gallery.EXAMPLES_DIR, src
    if path.is_dir():
        raise DesignError(src, [("", "is a folder; expected a design file (.toml) or a built-in example name")])
    if path.suffix or "/" in src or path.exists():
        hint = did_you_mean(src, gallery.names())
        raise DesignError(src, [("", f"no such design file{hint}")])
    raise DesignError(src, [("", f"neither a design file nor a built-in example{did_you_mean(src, gallery.names())}"
                                 f"; run `ctubes examples` for the list")])


def parse_toml(text: str, label: str) -> dict:
    """Parse TOML text; invalid or too deeply nested text is a :class:`DesignError` naming ``label``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DesignError(label, [("", f"not valid TOML: {exc}")]) from None
    except RecursionError:
        raise DesignError(label, [("", "nested too deeply (arrays or inline tables hundreds of levels deep)")]
                          ) from None


def apply_overrides(doc: dict, overrides, label: str) -> dict:
    """Apply ``KEY.PATH=VALUE`` strings (VALUE in TOML syntax, bare words as strings) to a parsed design.

    Integer path parts index arrays of tables: ``stages.0.max_iterations=5``.

    >>> apply_overrides({"a": {"b": 1}}, ["a.b=2", "a.c=word"], "x")
    {'a': {'b': 2, 'c': 'word'}}
    """
    doc = copy.deepcopy(doc)
    for item in overrides or ():
        if "=" not in item:
            raise DesignError(label, [("", f"override {item!r}: expected KEY.PATH=VALUE")])
        path, raw = item.split("=", 1)
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        except RecursionError:
            raise DesignError(label, [(path, "override: the value is nested too deeply")]) from None
        parts = path.strip().split(".")
        if not all(parts):
            raise DesignError(label, [(path, "override: expected a key path such as directrix.M")])
        node = doc
        for n, part in enumerate(parts[:-1]):
            node = _override_step(node, part, parts[n + 1], ".".join(parts[:n + 1]), path, label)
        _override_set(node, parts[-1], value, path, label)
    return doc


def _override_step(node, part: str, nxt: str, where: str, path: str, label: str):
    """The child ``part`` of ``node`` (created as a table or array when missing) on the way along ``path``."""
    if isinstance(node, list):
        try:
            return node[int(part)]
        except (ValueError, IndexError):
            raise DesignError(label, [(path, f"override: no entry {part!r} in {where.rpartition('.')[0]}")]
                              ) from None
    if not isinstance(node, dict):
        raise DesignError(label, [(path, f"override: {where.rpartition('.')[0]} is a value, not a table")])
    if part not in node:
        node[part] = [] if nxt.isdigit() else {}
    child = node[part]
    if not isinstance(child, dict | list):
        raise DesignError(label, [(path, f"override: {where} is a value ({_short(child)}), not a table")])
    return child


def _override_set(node, last: str, value, path: str, label: str) -> None:
    if isinstance(node, list):
        try:
            node[int(last)] = value
        except (ValueError, IndexError):
            raise DesignError(label, [(path, f"override: no entry {last!r}")]) from None
    else:
        node[last] = value


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def load_design(source, overrides=None, max_iterations: int | None = None) -> Design:
    """Read, validate and check a design file or a built-in example.

    Parameters
    ----------
    source : str or Path
        A TOML file, or the name of a built-in example (``ctubes examples``).
    overrides : list of str, optional
        ``KEY.PATH=VALUE`` edits applied before validation (see :func:`apply_overrides`).
    max_iterations : int, optional
        Cap on every stage's ``max_iterations`` (quick runs, tests).

    Raises
    ------
    DesignError
        Listing the file, each key path and what was expected.
    """
    text, label, base_dir, stem = read_source(source)
    raw = apply_overrides(parse_toml(text, label), overrides, label)
    return design_from_dict(raw, label, base_dir, stem, text=text, max_iterations=max_iterations)


def design_from_dict(raw: dict, label: str, base_dir: Path = Path("."), stem: str = "design", text: str = "",
                     max_iterations: int | None = None) -> Design:
    """Validate a parsed design document and build its :class:`Design` (what :func:`load_design` does after parsing).

    Parameters
    ----------
    raw : dict
        The parsed TOML (not modified).
    label : str
        Names the source in messages.
    base_dir : Path
        Folder that relative paths resolve against.
    stem : str
        The name when ``[design] name`` is empty.

    Raises
    ------
    DesignError
        Listing each key path and what was expected.
    """
    doc = validate(copy.deepcopy(raw), label)
    if max_iterations is not None:
        for stage in doc["stages"]:
            stage["max_iterations"] = min(stage["max_iterations"], int(max_iterations))
    problems: list[tuple[str, str]] = []
    _check_directrix(doc, base_dir, problems)
    _check_generatrix(doc, problems)
    _check_symmetry(doc, problems)
    _check_stages(doc, problems, base_dir)
    _check_fabrication(doc, problems)
    _check_state(doc, problems)
    from ctubes.design.features import check as _check_features
    _check_features(doc, problems)
    if problems:
        raise DesignError(label, problems)
    doc["design"]["name"] = doc["design"]["name"] or stem
    return Design.from_doc(doc, source=label, base_dir=base_dir, text=text)


def _check_directrix(doc, base_dir: Path, problems) -> None:
    d = doc["directrix"]
    given = [k for k in ("curve", "points", "file") if d[k] not in ("", None)]
    if len(given) != 1:
        problems.append(("directrix", "expected exactly one of curve, points, file; got "
                         + (", ".join(given) if given else "none")))
        return
    if d["curve"]:
        names = list(CURVES)
        if d["curve"] not in names:
            problems.append(("directrix.curve", f"unknown curve {d['curve']!r}{did_you_mean(d['curve'], names)}; "
                             f"expected one of {', '.join(names)}"))
        else:
            allowed = list(CURVES[d["curve"]].defaults)
            for p, v in d["params"].items():
                if p not in allowed:
                    problems.append((f"directrix.params.{p}", f"unknown parameter of {d['curve']!r}"
                                     f"{did_you_mean(p, allowed)}; expected some of {', '.join(allowed) or 'none'}"))
                elif isinstance(v, bool) or not isinstance(v, int | float):
                    problems.append((f"directrix.params.{p}", f"expected a number, got {v!r}"))
    elif d["params"]:
        problems.append(("directrix.params", "only valid with directrix.curve"))
    if d["points"] is not None:
        pts = np.asarray(d["points"], dtype=float) if _rectangular(d["points"]) else None
        if pts is None or pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            problems.append(("directrix.points", "expected a list of at least 2 [x, y, z] points"))
    if d["file"]:
        path = (base_dir / d["file"]).expanduser()
        why = _not_a_data_file(path)
        if why:
            problems.append(("directrix.file", f"{str(path)!r} {why}"))
        else:
            from ctubes.core.curves import load_polyline
            try:
                pts = np.asarray(load_polyline(path), dtype=float)
                if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2 or not np.isfinite(pts).all():
                    problems.append(("directrix.file", f"{str(path)!r}: expected at least 2 finite [x, y, z] "
                                     f"points, got shape {pts.shape}"))
            except (CTubeError, TypeError, ValueError, OverflowError) as exc:
                problems.append(("directrix.file", f"{str(path)!r} could not be read as a polyline: {exc}"))
        d["file"] = str(path)
    if len(d["offset"]) != 3:
        problems.append(("directrix.offset", f"expected 3 numbers, got {len(d['offset'])}"))
    if d["M"] < d["K"]:
        problems.append(("directrix.M", f"expected M >= K = {d['K']} (M samples of a K-point spline), got {d['M']}"))


def _not_a_data_file(path: Path) -> str:
    """Why ``path`` cannot be read as a data file (curve, mesh), or ``''``: it must be a regular file, not huge."""
    import stat

    try:
        info = path.stat()
    except OSError:
        return "does not exist"
    if not stat.S_ISREG(info.st_mode):
        return "is not a regular file (a folder, a pipe or a device)"
    if info.st_size > 20 * MAX_FILE_BYTES:
        return f"has {info.st_size} bytes; expected at most {20 * MAX_FILE_BYTES}"
    return ""


def _rectangular(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    return True


def _check_generatrix(doc, problems) -> None:
    g = doc["generatrix"]
    if g["kind"] == "line_network":
        _check_network(g, problems)
        return
    if g["edges"] is not None or g["preset"]:
        problems.append(("generatrix.edges" if g["edges"] is not None else "generatrix.preset",
                         "only valid with kind = 'line_network'"))
    if g["kind"] == "regular":
        if g["points"] is not None:
            problems.append(("generatrix.points", "only valid with kind = 'polygon' or 'offsets'"))
        if not g["closed"] and g["sides"] < 2:
            problems.append(("generatrix.sides", "expected at least 2"))
        if g["closed"] and g["sides"] < 3:
            problems.append(("generatrix.sides", f"expected at least 3 for a closed polygon, got {g['sides']}"))
        return
    width = 2 if g["kind"] == "polygon" else 3
    pts = g["points"]
    if pts is None:
        problems.append(("generatrix.points", f"missing required key for kind = {g['kind']!r}: "
                         f"a list of [{', '.join('xyz'[:width])}] points"))
        return
    arr = np.asarray(pts, dtype=float) if _rectangular(pts) else None
    least = 3 if g["closed"] else 2
    if arr is None or arr.ndim != 2 or arr.shape[1] != width or len(arr) < least:
        problems.append(("generatrix.points", f"expected at least {least} points of {width} coordinates for "
                         f"kind = {g['kind']!r}, got shape {None if arr is None else arr.shape}"))
        return
    ring = np.vstack([arr, arr[:1]]) if g["closed"] else arr
    gaps = np.linalg.norm(np.diff(ring[:, :2], axis=0), axis=1)
    if (gaps <= 1e-12 * max(float(np.ptp(arr[:, :2])), 1e-300)).any():
        k = int(np.flatnonzero(gaps <= 1e-12 * max(float(np.ptp(arr[:, :2])), 1e-300))[0])
        problems.append(("generatrix.points", f"points {k} and {(k + 1) % len(arr)} coincide: that strip would "
                         "have zero width"))


def _check_network(g, problems) -> None:
    if g["preset"] == "hollow_beam":
        if g["points"] is not None or g["edges"] is not None:
            problems.append(("generatrix.preset", "give either preset = 'hollow_beam' or points and edges"))
        if g["sides"] < 3:
            problems.append(("generatrix.sides", f"expected at least 3 for a hollow beam, got {g['sides']}"))
        if not g["outer"] > g["inner"]:
            problems.append(("generatrix.inner", f"expected inner < outer = {g['outer']:g}, got {g['inner']:g}"))
        return
    pts, edges = g["points"], g["edges"]
    arr = np.asarray(pts, dtype=float) if pts is not None and _rectangular(pts) else None
    if arr is None or arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 2:
        problems.append(("generatrix.points", "expected at least 2 points [x, y] for kind = 'line_network' "
                         f"(or preset = 'hollow_beam'), got shape {None if arr is None else arr.shape}"))
        return
    e = np.asarray(edges) if edges is not None and _rectangular(edges) else None
    if e is None or e.ndim != 2 or e.shape[1] != 2 or len(e) < 1 or not np.all(e == np.round(e)) \
            or e.min() < 0 or e.max() >= len(arr) or (e[:, 0] == e[:, 1]).any():
        problems.append(("generatrix.edges", f"expected pairs [i, j] of distinct indices in 0..{len(arr) - 1}, "
                         f"got {edges!r}"[:200]))


def _check_symmetry(doc, problems) -> None:
    s = doc["symmetry"]
    if s is None:
        return
    for key in ("axis", "center", "plane_normal"):
        if len(s[key]) != 3:
            problems.append((f"symmetry.{key}", f"expected 3 numbers, got {len(s[key])}"))
    vec = "axis" if s["kind"] == "rotation" else "plane_normal"
    if len(s[vec]) == 3 and np.linalg.norm(s[vec]) == 0:
        problems.append((f"symmetry.{vec}", "expected a non-zero vector"))
    if s["kind"] == "mirror" and _directrix_closed(doc["directrix"]) and (doc["directrix"]["M"] - 1) % 2:
        problems.append(("directrix.M", f"expected an odd M (an even number of edges) for a mirrored closed "
                         f"directrix, got {doc['directrix']['M']}"))
    if s["kind"] == "rotation":
        d = doc["directrix"]
        n = s["order"]
        closed = _directrix_closed(d)
        if not closed:
            problems.append(("symmetry.kind", "a rotational symmetry needs a closed directrix; this one is open "
                             "(use kind = 'mirror', or a closed curve)"))
            return
        if s["step"] and (s["step"] >= n or math.gcd(s["step"], n) != 1):
            problems.append(("symmetry.step", f"expected 0 (find it) or an integer from 1 to {n - 1} with no "
                             f"common factor with the order {n}, got {s['step']}"))
        if closed and d["K"] % n:
            problems.append(("directrix.K", f"expected a multiple of the symmetry order {n}, got {d['K']}"))
        if closed and (d["M"] - 1) % n:
            problems.append(("directrix.M", f"expected M - 1 to be a multiple of the symmetry order {n} "
                             f"(e.g. {n * max(1, (d['M'] - 1) // n) + 1}), got {d['M']}"))


def _directrix_closed(d) -> bool:
    if d["curve"]:
        try:
            return CURVES[d["curve"]].closed
        except KeyError:
            return False
    return bool(d["closed"])


def _term_registry():
    try:
        from ctubes.optimize import TERMS
    except ImportError:
        return None
    return TERMS


def _arg_type_ok(spec_type, value) -> bool:
    """Loose check of a term argument against its ``ArgInfo.type`` string (``"int"``, ``"float | list[float]"``)."""
    if not isinstance(spec_type, str):
        return True
    ok = False
    for alt in (a.strip() for a in spec_type.split(" | ")):
        if alt == "int":
            ok |= isinstance(value, int) and not isinstance(value, bool)
        elif alt == "float":
            ok |= isinstance(value, int | float) and not isinstance(value, bool)
        elif alt == "bool":
            ok |= isinstance(value, bool)
        elif alt in ("str", "path"):
            ok |= isinstance(value, str)
        elif alt.startswith(("list", "[")):
            ok |= isinstance(value, list)
        elif alt == "null":
            continue
        else:
            return True  # a type we do not know how to check
    return ok


def _check_stages(doc, problems, base_dir: Path = Path(".")) -> None:
    terms = _term_registry()
    d = doc["directrix"]
    for n, stage in enumerate(doc["stages"]):
        where = f"stages[{n}]"
        for v in stage["variables"]:
            if v not in VARIABLES:
                problems.append((f"{where}.variables", f"unknown variable {v!r}{did_you_mean(v, VARIABLES)}; "
                                 f"expected some of {', '.join(VARIABLES)}"))
        if not stage["variables"]:
            problems.append((f"{where}.variables", "expected at least one variable"))
        elif set(stage["variables"]) <= {"theta", "scale"}:
            problems.append((f"{where}.variables", f"expected at least one of control_points, plane_normals, apex "
                             f"besides {', '.join(stage['variables'])}: alone they only turn and scale the "
                             "cross-section, which the objective can drive to zero"))
        for var, idx in stage["freeze"].items():
            if var not in VARIABLES:
                problems.append((f"{where}.freeze.{var}", f"unknown variable{did_you_mean(var, VARIABLES)}"))
                continue
            if var not in stage["variables"]:
                problems.append((f"{where}.freeze.{var}", f"freezes {var!r}, which the stage does not free"))
            if not isinstance(idx, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in idx):
                problems.append((f"{where}.freeze.{var}", f"expected a list of integer indices, got {idx!r}"))
                continue
            size = {"control_points": d["K"], "plane_normals": d["M"], "apex": d["M"]}.get(var, 1)
            for i in idx:
                if not -size <= i < size:
                    problems.append((f"{where}.freeze.{var}", f"index {i} out of range for {size} entries"))
        if not stage["terms"]:
            problems.append((f"{where}.terms", "expected at least one term"))
        for m, term in enumerate(stage["terms"]):
            _check_term(term, f"{where}.terms[{m}]", terms, problems, base_dir)


def _builtin_surfaces() -> tuple:
    from ctubes.design.build import BUILTIN_SURFACES

    return tuple(BUILTIN_SURFACES)


def _check_term(term, where, terms, problems, base_dir: Path = Path(".")) -> None:
    if terms is None:
        return  # optimizer not installed: names are checked when it is
    name = term["name"]
    if name not in terms:
        problems.append((f"{where}.name", f"unknown term {name!r}{did_you_mean(name, terms)}; "
                         f"expected one of {', '.join(terms)}"))
        return
    spec = terms[name].args
    for arg, value in term["args"].items():
        if arg not in spec:
            problems.append((f"{where}.args.{arg}", f"unknown argument of {name!r}{did_you_mean(arg, spec)}; "
                             f"expected some of {', '.join(spec) or 'none'}"))
        elif not _arg_type_ok(getattr(spec[arg], "type", None), value):
            problems.append((f"{where}.args.{arg}", f"expected {spec[arg].type}, got {value!r}"))
    mesh = term["args"].get("mesh")
    if name == "surface" and isinstance(mesh, str) and mesh.partition(":")[0] not in _builtin_surfaces():
        why = _not_a_data_file((base_dir / mesh).expanduser())
        if why:
            problems.append((f"{where}.args.mesh", f"{str(base_dir / mesh)!r} {why}; expected a mesh file (OBJ, "
                             f"PLY, STL, OFF) or one of {', '.join(_builtin_surfaces())}"))
    for arg, info in spec.items():
        if getattr(info, "required", False) and arg not in term["args"]:
            problems.append((f"{where}.args.{arg}", f"missing required argument of {name!r}: {info.doc}"))


def _check_fabrication(doc, problems) -> None:
    from ctubes.fabrication.options import FORMATS

    f = doc["fabrication"]
    bad = False
    for fmt in f["formats"]:
        if fmt not in FORMATS:
            bad = True
            problems.append(("fabrication.formats", f"unknown format {fmt!r}{did_you_mean(fmt, FORMATS)}; "
                             f"expected some of {', '.join(FORMATS)}"))
    if bad:
        return
    _check_fabrication_limits(doc, problems)
    from ctubes.design.build import fabrication_options
    try:
        fabrication_options(doc)
    except CTubeError as exc:
        text = str(exc)
        path, _, msg = text.partition(": ")
        if path.startswith("fabrication.") and msg:
            name = path.split(".", 1)[1]
            if name in UNIT_FIELDS.values():
                path = "units." + next(k for k, v in UNIT_FIELDS.items() if v == name)
            problems.append((path, msg))
        else:
            problems.append(("fabrication", text))


#: Largest physical size (mm) of the built object or of a sheet: a tube of 100 m is not cut from sheets.
MAX_SIZE_MM = 100_000.0
_COLOR = re.compile(r"#(?:[0-9a-fA-F]{3}|[0-9a-fA-F]{6})")


def _check_fabrication_limits(doc, problems) -> None:
    """Values that would make the fabrication fail or run away, refused before any work."""
    from ctubes.fabrication.options import MM_PER_UNIT

    f, u = doc["fabrication"], doc["units"]
    mm = MM_PER_UNIT.get(u["length"], 1.0)
    for key in ("cut_color", "score_color", "engrave_color"):
        if key in f and isinstance(f[key], str) and not _COLOR.fullmatch(f[key]):
            problems.append((f"fabrication.{key}", f"expected a colour #rrggbb (or #rgb), got {_short(f[key])}"))
    for key in ("target_length", "tube_radius"):
        if u[key] * mm > MAX_SIZE_MM:
            problems.append((f"units.{key}", f"expected at most {MAX_SIZE_MM / mm:g} {u['length']} "
                             f"({MAX_SIZE_MM / 1000:g} m), got {u[key]:g}"))
    for key in ("sheet_width", "sheet_height"):
        if f.get(key, 0) * mm > MAX_SIZE_MM:
            problems.append((f"fabrication.{key}", f"expected at most {MAX_SIZE_MM / mm:g} {u['length']}, got "
                             f"{f[key]:g}"))
    sheet = min(f.get("sheet_width", 600.0), f.get("sheet_height", 400.0))
    for key in ("kerf", "spacing"):
        if f.get(key, 0) >= sheet / 4:
            problems.append((f"fabrication.{key}", f"expected less than a quarter of the sheet's short side "
                             f"({sheet / 4:g} {u['length']}), got {f[key]:g}"))
    if f.get("hole_spacing", 8.0) < max(f.get("hole_diameter", 1.0), 0.5 / mm):
        problems.append(("fabrication.hole_spacing", f"expected at least the hole diameter "
                         f"({f.get('hole_diameter', 1.0):g}) and 0.5 mm, got {f['hole_spacing']:g}"))


def _check_state(doc, problems) -> None:
    state = doc["state"]
    if state is None:
        return
    d = doc["directrix"]
    for key in state:
        if key not in VARIABLES:
            problems.append((f"state.{key}", f"unknown variable{did_you_mean(key, VARIABLES)}"))
    M, K = d["M"], d["K"]
    shapes = {"control_points": [(K, 3)], "plane_normals": [(M, 3), (M, None, 3)], "apex": [(M,)]}
    for key, allowed in shapes.items():
        if key not in state:
            continue
        value = state[key]
        arr = _finite_array(value)
        text = " or ".join("(" + ", ".join("N" if n is None else str(n) for n in a) + ("," if len(a) == 1 else "")
                           + ")" for a in allowed)
        if arr is None or not any(arr.ndim == len(a) and all(n is None or n == m for n, m in zip(a, arr.shape,
                                                                                                   strict=True))
                                  for a in allowed):
            got = f"shape {arr.shape}" if arr is not None else _short(value)
            problems.append((f"state.{key}", f"expected finite numbers of shape {text}, got {got}"))
        elif key == "apex" and (arr == 0).any():
            problems.append(("state.apex", f"expected non-zero values (0 puts the cone apex on the directrix), got "
                             f"{int((arr == 0).sum())} zero(s)"))
    for key in ("theta", "scale"):
        if key in state:
            v = state[key]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or abs(v) > 1e100:
                problems.append((f"state.{key}", f"expected a finite number, got {_short(v)}"))
            elif key == "scale" and v == 0:
                problems.append(("state.scale", "expected a non-zero factor, got 0"))


def _finite_array(value) -> np.ndarray | None:
    """``value`` as a float array when it is a rectangular nested list of finite numbers, else None."""
    if not isinstance(value, list) or not _rectangular(value):
        return None
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None
    return arr if np.isfinite(arr).all() else None
