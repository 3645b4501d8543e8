"""What the explorer starts from: a design file, a gallery example, a curve name or a design object.

:func:`resolve_design` turns any of them into the page's :class:`ctubes.design.model.Design` (in the
page's normal form, :func:`ctubes.explorer.design.page_design`) and the design file (whose stages,
fabrication and units the page reuses), or refuses a tube network (Fig. 21) with the commands that
handle it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ctubes.design.model import Design
from ctubes.errors import FeatureUnavailableError
from ctubes.explorer.design import Page, PageView, TubeNetworkDesignError, example_design, page_design

__all__ = ["resolve_design"]


def resolve_design(source=None):
    """The page (its Design and view) and the design file (or None) from what the CLI passes.

    Parameters
    ----------
    source : None, str, Path, ctubes.design.Design, ctubes.explorer.design.Page or ctubes.optimize.TubeParams
        A design file, a gallery example name, a built-in curve name (``trefoil``), or a
        design object; None gives the trefoil.

    Returns
    -------
    (ctubes.explorer.design.Page, ctubes.design.model.Design or None)
        The page's Design is in the page's normal form (:func:`ctubes.explorer.design.page_design`); its view
        selects the file's first stage (or the first preset).
    """
    if isinstance(source, Page):
        return source, None
    design, base = _resolve(source)
    from ctubes.explorer.stages import stage_names

    return Page(design, PageView(stage=stage_names(design, Page(design).kind)[0])), base


def _resolve(source):
    if source is None:
        return _default_design()
    if isinstance(source, Design):
        return page_design(source), source
    if hasattr(source, "control_points") and hasattr(source, "profile"):
        return _from_params(source, "design"), None
    from ctubes.core.curves import CURVES

    text = str(source)
    if text in CURVES and not Path(text).is_file():
        return example_design(text, K=18, M=199), None
    try:
        from ctubes.design import load_design
    except ImportError as exc:
        raise FeatureUnavailableError(f"design files are not available ({exc}); pass a curve name") from None
    _refuse_tube_network(text)
    base = load_design(text)
    return page_design(base), base


#: The page's default design: the trefoil at the size of the trefoil lamp (tube radius 12 mm, about 25 cm
#: across), so its sheets hold parts of a real size (issue 13 H), without the lamp's symmetry or stages.
DEFAULT_DESIGN = {"design": {"name": "trefoil"}, "directrix": {"curve": "trefoil", "K": 18, "M": 199},
                  "generatrix": {"kind": "regular", "sides": 3, "circumradius": 0.3},
                  "units": {"length": "mm", "tube_radius": 12.0}}


def _default_design():
    from ctubes.design.load import design_from_dict

    base = design_from_dict(DEFAULT_DESIGN, "explorer default", Path("."), "trefoil")
    return page_design(base), base


def _refuse_tube_network(source: str) -> None:
    """Raise :class:`TubeNetworkDesignError` for a ``[network]`` design (Fig. 21): the explorer edits one tube."""
    try:
        from ctubes.design.network import is_network_design
    except ImportError:
        return
    if not is_network_design(source):
        return
    raise TubeNetworkDesignError(
        f"{source}: this is a network of tubes between connectors (a [network] table, Fig. 21); the explorer "
        f"edits single tubes. Run `ctubes run {source}` to optimize the network and write its outputs "
        f"(`ctubes check {source}` validates it), or `ctubes explore {source} --snapshot network.html` to look "
        f"at it in 3D.")


def _from_params(params, name: str) -> Design:
    """The page's Design of a :class:`ctubes.optimize.TubeParams` (a regular polygon when its profile is one)."""
    from ctubes.core.generatrix import regular_polygon
    from ctubes.design.load import design_from_dict

    prof = np.asarray(params.profile, dtype=float)
    radius = float(np.linalg.norm(prof[:, :2], axis=1).mean())
    regular = regular_polygon(len(prof), radius) if len(prof) >= 3 and params.closed_generatrix else None
    theta = float(np.degrees(params.theta))
    if regular is not None and regular.shape == prof.shape and np.allclose(regular, prof,
                                                                          atol=1e-12 * max(radius, 1e-300)):
        generatrix = {"kind": "regular", "sides": len(prof), "circumradius": radius, "theta": theta}
    else:
        generatrix = {"kind": "offsets" if prof.shape[1] == 3 else "polygon", "points": prof.tolist(),
                      "closed": bool(params.closed_generatrix), "theta": theta}
    Q = np.asarray(params.control_points, dtype=float)
    doc = {"design": {"name": name}, "generatrix": generatrix,
           "directrix": {"points": Q.tolist(), "closed": bool(params.closed), "K": len(Q), "M": int(params.M)}}
    return page_design(design_from_dict(doc, "explorer", Path("."), name), params)
