"""``design.lock.toml``: the design as loaded plus a ``[state]`` table with the final variables.

Floats are written with ``repr``, which round-trips exactly, so loading the lock file
rebuilds the optimized tube bit for bit.

>>> text = toml_dumps({"a": {"x": 0.1, "v": [[1.0, 2.0]], "s": "hi"}})
>>> import tomllib; tomllib.loads(text) == {"a": {"x": 0.1, "v": [[1.0, 2.0]], "s": "hi"}}
True
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["lock_text", "state_of", "toml_dumps"]


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    if isinstance(v, str):
        return '"' + "".join(_char(c) for c in v) + '"'
    if isinstance(v, np.ndarray):
        return _value(v.tolist())
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _char(c: str) -> str:
    if c in '"\\':
        return "\\" + c
    if ord(c) < 0x20 or ord(c) == 0x7F:
        return f"\\u{ord(c):04x}"
    return c


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _value(k)


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def toml_dumps(doc: dict, prefix: str = "") -> str:
    """TOML text of a nested dict (tables, arrays of tables, scalars, numeric lists); None values are left out."""
    lines = []
    scalars = {k: v for k, v in doc.items() if v is not None and not isinstance(v, dict) and not _is_table_array(v)}
    for k, v in scalars.items():
        lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in doc.items():
        name = f"{prefix}.{_key(k)}" if prefix else _key(k)
        if isinstance(v, dict):
            lines.append("")
            lines.append(f"[{name}]")
            lines.append(toml_dumps(v, name).strip("\n"))
        elif _is_table_array(v):
            for item in v:
                lines.append("")
                lines.append(f"[[{name}]]")
                lines.append(toml_dumps(item, name).strip("\n"))
    return "\n".join(line for line in lines if line is not None).strip("\n") + "\n"


def state_of(params) -> dict:
    """The ``[state]`` table of a :class:`ctubes.optimize.TubeParams`: every variable, as nested lists."""
    state = {"control_points": np.asarray(params.control_points).tolist(), "theta": float(params.theta),
             "scale": float(params.scale)}
    if params.plane_normals is not None:
        state["plane_normals"] = np.asarray(params.plane_normals).tolist()
    if params.apex is not None:
        state["apex"] = np.asarray(params.apex).tolist()
    return state


def lock_text(design, params, header: str | None = None) -> str:
    """The lock file of ``design`` (a :class:`ctubes.design.model.Design`) with the final ``params``.

    The ``[state]`` table holds the variables of ``params`` (a :class:`ctubes.optimize.TubeParams`);
    everything else is the design as loaded (overrides applied, a curve file's path made absolute),
    written by :meth:`ctubes.design.model.Design.to_toml`.
    """
    if header is None:
        header = (f"# Locked design {design.name!r}: the design as run, with the final variables in [state].\n"
                  f"# `ctubes run` on this file starts from [state]; `ctubes export` rebuilds the tube from it.\n\n")
    return design.replace(state=state_of(params)).to_toml(header)
