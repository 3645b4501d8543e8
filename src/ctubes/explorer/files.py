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

from ctubes.errors import CTubeError
from ctubes.explorer.design import ExplorerDesign, profile_radius
from ctubes.io.atomic import atomic_write_text


class FeatureUnavailableError(CTubeError):
    """A package the explorer hands work to (optimize, design, fabrication) is not installed yet."""


def tube_params(design: ExplorerDesign):
    """The :class:`ctubes.optimize.TubeParams` of ``design``.

    Raises
    ------
    FeatureUnavailableError
        ``ctubes.optimize`` is missing.
    """
    try:
        from ctubes.optimize.params import TubeParams
    except ImportError as exc:
        raise FeatureUnavailableError(f"optimization is not available: {exc}") from None
    normals = np.asarray(design.plane_normals) if design.normal_mode == "custom" else None
    apex = None if design.apex_mode == "ones" else design.apex_values()
    return TubeParams(control_points=np.array(design.control_points), closed=bool(design.closed), M=int(design.M),
                      profile=design.profile(), closed_generatrix=design.closed_generatrix, plane_normals=normals,
                      apex=None if apex is None else np.array(apex), theta=float(np.radians(design.theta)),
                      scale=1.0)


def from_tube_params(params, like: ExplorerDesign) -> ExplorerDesign:
    """The explorer design of optimized ``params``, keeping ``like``'s page settings.

    ``scale`` is folded into the generatrix radius; custom normals and apex switch
    their modes to ``"custom"``.
    """
    changes = {"control_points": np.asarray(params.control_points, dtype=float), "closed": bool(params.closed),
               "M": int(params.M), "theta": float(np.degrees(params.theta)),
               "radius": float(like.radius * params.scale)}
    if params.plane_normals is not None:
        changes.update(normal_mode="custom", plane_normals=np.asarray(params.plane_normals, dtype=float))
    if params.apex is not None:
        changes.update(apex_mode="custom", apex=np.asarray(params.apex, dtype=float))
    return like.replace(**changes)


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
    stages = doc.get("stages") or []
    if not stages and d.kind == "tube":  # the page cannot optimize the other kinds, so it adds no stage to them
        stages = [{"name": d.stage, "variables": ["control_points"], "max_iterations": 200,
                   "terms": [{"name": "target_fit", "weight": 1.0}, {"name": "closure", "weight": 1.0}]}]
    for stage in stages:
        for term in stage.get("terms", []):
            if term.get("name") in d.weights:
                term["weight"] = float(d.weights[term["name"]])
    doc["stages"] = stages
    return doc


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


def design_text(d: ExplorerDesign, base=None) -> str:
    """TOML text of the design file for ``d``, with the exact variables in ``[state]``.

    Raises
    ------
    FeatureUnavailableError
        ``ctubes.design`` is missing.
    """
    try:
        from ctubes.design.load import Design
        from ctubes.design.lock import _strip_none, lock_text
    except ImportError as exc:
        raise FeatureUnavailableError(f"design files are not available: {exc}") from None
    doc = _strip_none(design_document(d, base))
    shell = Design(name=d.name, source="explorer", base_dir=Path("."), doc=doc, text="")
    text = lock_text(shell, tube_params(d))
    return text.replace("# Locked design", "# Saved from the ctubes explorer: design", 1)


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
