"""Save and Export: the page's Design as a design file, and its fabrication files.

Save writes :meth:`ctubes.design.model.Design.to_toml` of the page's Design (the same TOML the CLI
reads), with a ``[state]`` table holding the exact variables, so loading the file rebuilds the tube
on screen bit for bit. Export hands the tube to ``ctubes.fabrication.fabricate``.
"""

from __future__ import annotations

import dataclasses
import io
import zipfile
from pathlib import Path

from ctubes.errors import CTubeError, FeatureUnavailableError
from ctubes.explorer.design import Page
from ctubes.io.atomic import atomic_write_text

__all__ = ["FeatureUnavailableError", "design_of", "design_text", "export_fabrication", "page_params",
           "save_design", "sheets_png", "zip_files"]


def _design(d):
    return d.design if isinstance(d, Page) else d


def page_params(design):
    """The :class:`ctubes.optimize.TubeParams` of the page's Design (what Optimize starts from), through the one
    conversion :func:`ctubes.design.build.tube_params`.

    Raises
    ------
    FeatureUnavailableError
        ``ctubes.optimize`` is missing.
    """
    try:
        from ctubes.design.build import tube_params
    except ImportError as exc:
        raise FeatureUnavailableError(f"optimization is not available: {exc}") from None
    return tube_params(_design(design))


def design_of(page, base=None):
    """The page's Design as a design file holds it: validated as the loader validates a file, with the exact
    variables in ``state`` and without a stage the page added that has no term (all weights 0).

    Parameters
    ----------
    page : Page or ctubes.design.model.Design
    base : ctubes.design.model.Design, optional
        The design file the page started from (relative paths resolve against its folder).

    Raises
    ------
    DesignError
        The page's values do not make a valid design file (e.g. M < K).
    """
    from ctubes.design.load import design_from_dict
    from ctubes.design.lock import state_of
    from ctubes.design.model import prune_defaults
    from ctubes.design.schema import SCHEMA

    d = _design(page)
    kept = [s for s in d.stages if s.terms or (base is not None and s in base.stages)]
    doc = dataclasses.replace(d, stages=tuple(kept)).doc
    doc["state"] = state_of(page_params(d))
    base_dir = base.base_dir if base is not None else d.base_dir
    return design_from_dict(prune_defaults(doc, SCHEMA), "explorer", base_dir, d.name)


def design_text(page, base=None) -> str:
    """TOML text of the design file of the page (:meth:`ctubes.design.model.Design.to_toml` of :func:`design_of`)."""
    d = design_of(page, base)
    head = (f"# Saved from the ctubes explorer: design {d.name!r}, with the exact variables in [state].\n"
            f"# `ctubes run` on this file starts from [state]; `ctubes export` rebuilds the tube from it.\n\n")
    return d.to_toml(head)


def save_design(page, path, base=None) -> Path:
    """Write :func:`design_text` to ``path`` atomically, and check that it loads."""
    text = design_text(page, base)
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
