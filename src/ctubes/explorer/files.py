"""Save and Export: the explorer's design as a design file, and its fabrication files.

Save writes the same TOML the CLI reads (``ctubes.design``): the design the page
started from (or a minimal one built from the page's values), with the page's
generatrix, sampling, symmetry and weights, and a ``[state]`` table holding the
exact variables, so loading the file rebuilds the tube on screen bit for bit.
Export hands the tube to ``ctubes.fabrication.fabricate``.
"""

from __future__ import annotations

import copy
import io
import zipfile
from pathlib import Path

import numpy as np

from ctubes.errors import CTubeError, FeatureUnavailableError
from ctubes.explorer.design import ExplorerDesign, from_tube_params, page_params, profile_radius
from ctubes.explorer.stages import stage_spec
from ctubes.io.atomic import atomic_write_text

__all__ = ["FeatureUnavailableError", "design_document", "design_of", "design_text", "export_fabrication",
           "from_tube_params", "page_params", "save_design", "sheets_png", "zip_files"]


def _symmetry_table(d: ExplorerDesign) -> dict | None:
    if d.symmetry == "rotation":
        return {"kind": "rotation", "order": int(d.symmetry_order), "axis": list(d.symmetry_axis),
                "center": list(d.symmetry_center)}
    if d.symmetry == "mirror":
        return {"kind": "mirror", "plane_normal": list(d.mirror_normal), "center": list(d.symmetry_center)}
    return None


def design_document(d: ExplorerDesign, base=None) -> dict:
    """The design-file dict (before the ``[state]`` table) for the page's values.

    Parameters
    ----------
    d : ExplorerDesign
    base : ctubes.design.Design, optional
        The design file the page started from; its other keys (stages, fabrication, units) are kept.
    """
    doc = copy.deepcopy(base.doc) if base is not None else {}
    doc.pop("state", None)
    doc.setdefault("design", {})["name"] = d.name
    doc["directrix"] = {"points": np.asarray(d.control_points).tolist(), "closed": bool(d.closed), "K": d.K,
                        "M": int(d.M)}
    gen = {"kind": "regular", "sides": int(d.sides), "circumradius": float(d.radius), "theta": float(d.theta)}
    if d.kind == "line_network":
        gen = _network_table(d)
    elif d.kind == "cone_net":
        g0 = (base.doc.get("generatrix") or {}) if base is not None else {}
        # Only N and closed enter the cone-net; the polygon is what stages (if any) optimize.
        radius = float(g0["circumradius"]) if g0.get("kind") == "regular" else float(d.radius)
        gen = {"kind": "regular", "sides": int(d.N), "circumradius": radius, "closed": bool(d.closed_generatrix),
               "theta": float(d.theta)}
        doc["cone_net"] = {"apices": np.asarray(d.cone_apices).tolist(), "lengths": d.cone_net_lengths().tolist()}
    elif d.sides == 2 or d.profile_points is not None:
        prof = d.profile()
        gen = {"kind": "offsets" if prof.shape[1] == 3 else "polygon", "points": prof.tolist(),
               "closed": bool(d.closed_generatrix), "theta": float(d.theta)}
    doc["generatrix"] = gen
    tube = dict(doc.get("tube") or {})
    tube["apex"] = float(d.apex_value) if d.apex_mode == "constant" else 1.0
    tube["plane_normals"] = "bisector"
    doc["tube"] = tube
    sym = _symmetry_table(d)
    if sym is None:
        doc.pop("symmetry", None)
    else:
        doc["symmetry"] = sym
    doc["stages"] = _stages_table(d, base, doc.get("stages") or [])
    return doc


def _stages_table(d: ExplorerDesign, base, stages: list) -> list:
    """The file's stages with the page's stage as the page shows it: every term of weight > 0 (the terms the
    page's Optimize runs, with the file's arguments) and the page's iteration limit.

    A preset stage the file does not have is added after the file's stages; the page adds no stage to the
    kinds it cannot optimize (cone-nets) nor one whose weights are all 0.
    """
    stages = [dict(s) for s in stages]
    if d.kind == "cone_net":
        return stages
    variables, _, args, _ = stage_spec(base, d.kind, d.stage)
    args = {name: {**args.get(name, {}), **d.term_args.get(name, {})} for name in d.weights}
    terms = [{"name": name, "weight": float(w), **({"args": dict(args[name])} if args.get(name) else {})}
             for name, w in d.weights.items() if w > 0]
    names = [s.get("name") or f"stage-{n + 1}" for n, s in enumerate(stages)]
    if not terms:
        return stages
    if d.stage in names:
        stage = stages[names.index(d.stage)]
        stage.update(terms=terms, max_iterations=int(d.max_iterations))
    else:
        stages.append({"name": d.stage, "variables": list(variables), "max_iterations": int(d.max_iterations),
                       "terms": terms})
    return stages


def _network_table(d: ExplorerDesign) -> dict:
    """The ``kind = "line_network"`` generatrix table: the preset scaled to ``radius``, or points and edges."""
    if d.network_preset is not None:
        p = d.network_preset
        k = d.radius / profile_radius(d.profile_points)
        return {"kind": "line_network", "preset": "hollow_beam", "sides": int(d.sides), "outer": float(p["outer"]) * k,
                "inner": float(p["inner"]) * k, "supports": str(p["supports"]), "phase": float(p["phase"]),
                "theta": float(d.theta)}
    return {"kind": "line_network", "points": d.profile().tolist(), "edges": np.asarray(d.edges).tolist(),
            "theta": float(d.theta)}


def design_of(d: ExplorerDesign, base=None):
    """The typed :class:`ctubes.design.model.Design` of the page (validated as the loader validates a file),
    with the page's exact variables in ``state``.

    Raises
    ------
    DesignError
        The page's values do not make a valid design file (e.g. M < K).
    """
    from ctubes.design.load import design_from_dict
    from ctubes.design.lock import state_of

    doc = {k: v for k, v in design_document(d, base).items() if v is not None}
    doc["state"] = state_of(page_params(d))
    base_dir = base.base_dir if base is not None else Path(".")
    return design_from_dict(doc, "explorer", base_dir, d.name)


def design_text(d: ExplorerDesign, base=None) -> str:
    """TOML text of the design file for ``d`` (:meth:`ctubes.design.model.Design.to_toml` of :func:`design_of`)."""
    head = (f"# Saved from the ctubes explorer: design {d.name!r}, with the exact variables in [state].\n"
            f"# `ctubes run` on this file starts from [state]; `ctubes export` rebuilds the tube from it.\n\n")
    return design_of(d, base).to_toml(head)


def save_design(d: ExplorerDesign, path, base=None) -> Path:
    """Write :func:`design_text` to ``path`` atomically, and check that it loads."""
    text = design_text(d, base)
    path = Path(path)
    atomic_write_text(path, text)
    from ctubes.design import load_design

    load_design(str(path))
    return path


def _fabricate(tube, out_dir, base, **changes):
    try:
        from ctubes.fabrication import FabricationOptions, fabricate
    except ImportError as exc:
        raise FeatureUnavailableError(f"fabrication is not available: {exc}") from None
    options = None
    if base is not None:
        try:
            from ctubes.design import fabrication_options

            options = fabrication_options(base.doc, **changes)
        except (ImportError, CTubeError, KeyError, TypeError):
            options = None
    if options is None and changes:
        options = FabricationOptions(**changes)
    try:
        return fabricate(tube, options, out_dir=out_dir)
    except NotImplementedError as exc:
        raise FeatureUnavailableError(f"fabrication is not available yet: {exc}") from None


def export_fabrication(tube, out_dir, base=None) -> dict:
    """Write the fabrication files of ``tube`` into ``out_dir``: ``{kind: path}``.

    Uses the fabrication options of the design file the page started from, if any.

    Raises
    ------
    FeatureUnavailableError
        ``ctubes.fabrication`` is missing or not finished.
    """
    result = _fabricate(tube, out_dir, base)
    return {k: Path(v) for k, v in result.files.items()}


def sheets_png(tube, base=None, assembly: bool = False):
    """The fabrication layout as a PNG (every sheet with its parts and labels) and the FabricationResult.

    Written to a temporary folder and read back, so nothing is left on disk. With ``assembly`` the
    assembly map's PNG (the tube with each part's id where it goes) comes third.
    """
    import tempfile

    with tempfile.TemporaryDirectory(prefix="ctubes-sheets-") as tmp:
        result = _fabricate(tube, tmp, base, formats=("png", "assembly") if assembly else ("png",))
        png = Path(result.files["png"]).read_bytes()
        if assembly:
            return png, result, Path(result.files["assembly"]).read_bytes()
    return png, result


def zip_files(files: dict) -> bytes:
    """A zip archive (bytes) of ``{kind: path}``, for the page's download."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for path in files.values():
            p = Path(path)
            if p.is_file():
                z.write(p, arcname=p.name)
            elif p.is_dir():
                for f in sorted(p.rglob("*")):
                    if f.is_file():
                        z.write(f, arcname=str(f.relative_to(p.parent)))
    return buf.getvalue()
