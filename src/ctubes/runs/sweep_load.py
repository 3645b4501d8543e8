"""Loading the designs of a sweep: a ``[sweep]`` table taken out of the file, and a *recipe* for the workers.

The sweep loads every design where it is started (a bad value is a row at once). A worker gets a
recipe, not the loaded object: the design's text (without its ``[sweep]`` table, relative
``directrix.file`` made absolute), where it came from and the ``--set`` strings of its point; it
loads the design again. So a worker needs only ``ctubes`` installed, not the user's files or a
picklable design object.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

from ctubes.errors import DesignError, InvalidInputError
from ctubes.runs.sweep_spec import spec_from_table

__all__ = ["design_name", "load_recipe", "load_sweep_design", "recipe"]


def _read(source):
    """``(doc without [sweep], sweep table or None, label, base_dir, stem, gallery name or None, text)``."""
    from ctubes.design import gallery
    from ctubes.design.load import parse_toml, read_source

    text, label, base_dir, stem = read_source(source)
    doc = parse_toml(text, label)
    table = doc.pop("sweep", None)
    if table is not None and not isinstance(table, dict):
        raise InvalidInputError(f"{label}: [sweep]: expected a table, got {table!r}")
    name = str(source) if str(source) in gallery.names() and not Path(str(source)).is_file() else None
    return doc, table, label, base_dir, stem, name, text


def design_name(source) -> str:
    """``[design] name`` of a design file or example (its stem when unnamed), without validating it."""
    doc, _, _, _, stem, _, _ = _read(source)
    design = doc.get("design")
    name = design.get("name") if isinstance(design, dict) else None
    return name if isinstance(name, str) and name else stem


def recipe(source, overrides=(), max_iterations=None) -> dict:
    """What a worker needs to load the design of ``source`` with ``overrides`` (see :func:`load_recipe`)."""
    from ctubes.design.lock import toml_dumps
    from ctubes.design.network import is_network_design

    doc, table, label, base_dir, stem, name, text = _read(source)
    out = {"label": label, "base_dir": str(base_dir), "stem": stem, "overrides": list(overrides),
           "max_iterations": max_iterations, "network": is_network_design(doc), "gallery": None, "text": None}
    if name is not None and table is None:
        out["gallery"] = name  # the workers have the gallery
        return out
    d = doc.get("directrix")
    relative = isinstance(d, dict) and isinstance(d.get("file"), str) and not Path(d["file"]).is_absolute()
    if relative:
        d["file"] = str((base_dir / d["file"]).expanduser())  # the copy is read from elsewhere
    out["text"] = toml_dumps(doc) if (table is not None or relative) else text
    return out


def load_recipe(r: dict):
    """Load a :func:`recipe`: a :class:`ctubes.design.Design`, or a tube network's run (``load_run``)."""
    from ctubes.design import load_design
    from ctubes.runs.pipeline import load_run

    def load(source):
        if r["network"]:
            kind = load_run(source, overrides=r["overrides"], max_iterations=r["max_iterations"])
            kind.source = r["label"]
            return kind
        design = load_design(source, overrides=r["overrides"], max_iterations=r["max_iterations"])
        return dataclasses.replace(design, source=r["label"], base_dir=Path(r["base_dir"]))

    if r["gallery"] is not None:
        return load(r["gallery"])
    with tempfile.TemporaryDirectory(prefix="ctubes-sweep-") as tmp:
        path = Path(tmp) / f"{r['stem']}.toml"
        path.write_text(r["text"], encoding="utf-8")
        try:
            return load(path)
        except DesignError as exc:  # name the user's file, not the copy
            raise DesignError(r["label"], exc.problems) from None


def load_sweep_design(source, overrides=(), max_iterations=None):
    """Load ``source`` with ``overrides``; a ``[sweep]`` table is taken out first and returned as a spec.

    Returns
    -------
    design : ctubes.design.Design, or a tube network's run (:func:`ctubes.runs.pipeline.load_run`)
    spec : SweepSpec or None
        From the file's ``[sweep]`` table, if it has one.
    """
    r = recipe(source, overrides, max_iterations)
    _, table, label, _, _, _, _ = _read(source)
    if table is not None and r["network"]:
        raise InvalidInputError(f"{label}: [sweep]: not read in a tube network design; give the sweep as "
                                "--grid, --random or --bisect")
    spec = None if table is None else spec_from_table(table, where=f"{label}: sweep")
    return load_recipe(r), spec
