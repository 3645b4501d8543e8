"""What the explorer starts from: a design file, a gallery example, a curve name or a design object.

:func:`resolve_design` turns any of them into the page's :class:`ExplorerDesign` and the design file
(whose stages, fabrication and units the page reuses), or refuses a tube network (Fig. 21) with the
commands that handle it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ctubes.explorer.design import (
    ExplorerDesign,
    TubeNetworkDesignError,
    example_design,
    profile_radius,
)
from ctubes.explorer.files import FeatureUnavailableError, from_tube_params

__all__ = ["resolve_design"]


def resolve_design(source=None):
    """An :class:`ExplorerDesign` and the design file (or None) from what the CLI passes.

    Parameters
    ----------
    source : None, str, Path, ExplorerDesign, ctubes.design.Design or ctubes.optimize.TubeParams
        A design file, a gallery example name, a built-in curve name (``trefoil``), or a
        design object; None gives the trefoil.

    Returns
    -------
    (ExplorerDesign, ctubes.design.Design or None)
    """
    if source is None:
        return _default_design()
    if isinstance(source, ExplorerDesign):
        return source, None
    if hasattr(source, "control_points") and hasattr(source, "profile"):
        return _from_params(source, "design"), None
    if hasattr(source, "doc") and hasattr(source, "stages"):
        return _from_design_file(source), source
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
    return _from_design_file(base), base


#: The page's default design: the trefoil at the size of the trefoil lamp (tube radius 12 mm, about 25 cm
#: across), so its sheets hold parts of a real size (issue 13 H), without the lamp's symmetry or stages.
DEFAULT_DESIGN = {"design": {"name": "trefoil"}, "directrix": {"curve": "trefoil", "K": 18, "M": 199},
                  "generatrix": {"kind": "regular", "sides": 3, "circumradius": 0.3},
                  "units": {"length": "mm", "tube_radius": 12.0}}


def _default_design():
    try:
        from ctubes.design.load import design_from_dict
    except ImportError:  # no design package: the bare trefoil, without units
        return example_design("trefoil", K=18, M=199, radius=0.3), None
    base = design_from_dict(DEFAULT_DESIGN, "explorer default", Path("."), "trefoil")
    return _from_design_file(base), base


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


def _from_params(params, name: str) -> ExplorerDesign:
    prof = np.asarray(params.profile, dtype=float)
    radius = profile_radius(prof)
    like = ExplorerDesign(control_points=params.control_points, closed=params.closed, M=params.M,
                          sides=len(prof) if params.closed_generatrix else 2, radius=radius, name=name)
    regular = like.profile()
    if not (regular.shape == prof.shape and np.allclose(regular, prof, atol=1e-12 * max(radius, 1e-300))):
        like = like.replace(sides=min(max(len(prof), 2), 24), profile_points=prof,
                            profile_closed=bool(params.closed_generatrix))
    return from_tube_params(params, like)


def _from_design_file(base) -> ExplorerDesign:
    from ctubes.design import tube_params as design_tube_params

    params = design_tube_params(base)
    d = _from_params(params, base.name)
    g = base.doc.get("generatrix", {})
    if g.get("kind") == "regular":
        d = d.replace(sides=int(g["sides"]), radius=float(g["circumradius"]) * float(g.get("scale", 1.0)))
    if g.get("kind") == "line_network":
        d = _with_network(d, base)
    if base.doc.get("cone_net") is not None:
        d = _with_cone_net(d, base.doc)
    s = base.doc.get("symmetry")
    if s:
        d = d.replace(symmetry=s["kind"], symmetry_order=max(2, int(s.get("order") or 2)),
                      symmetry_axis=tuple(s.get("axis", (0.0, 0.0, 1.0))),
                      symmetry_center=tuple(s.get("center", (0.0, 0.0, 0.0))),
                      mirror_normal=tuple(s.get("plane_normal", (1.0, 0.0, 0.0))))
    t = base.doc.get("tube", {})
    if float(t.get("apex", 1.0)) != 1.0 and d.apex_mode == "custom" and np.allclose(d.apex, d.apex[0]):
        d = d.replace(apex_mode="constant", apex_value=float(d.apex[0]), apex=None)
    if base.stages:
        d = d.replace(stage=base.stages[0].name or "stage-1", max_iterations=int(base.stages[0].max_iterations))
    return d


def _with_network(d: ExplorerDesign, base) -> ExplorerDesign:
    """The graph of a ``kind = "line_network"`` generatrix (Fig. 20); ``profile_points`` already holds its vertices."""
    from ctubes.design.build import network_generatrix

    g = base.doc["generatrix"]
    _, edges = network_generatrix(base)
    if g.get("preset") == "hollow_beam":
        preset = {"preset": "hollow_beam", "outer": float(g["outer"]), "inner": float(g["inner"]),
                  "supports": str(g["supports"]), "phase": float(g["phase"])}
        return d.replace(edges=edges, network_preset=preset, sides=int(g["sides"]))
    return d.replace(edges=edges)


def _with_cone_net(d: ExplorerDesign, doc: dict) -> ExplorerDesign:
    """A double cone-net (Appendix D): apices and lengths from ``[cone_net]``; its planes come from the apices."""
    from ctubes.variants.conenets import homogeneous_apices

    c = doc["cone_net"]
    lengths = np.asarray(c["lengths"], dtype=float)
    # The file's planes and profile do not enter the cone-net's construction (as in ctubes.runs.features).
    return d.replace(cone_apices=homogeneous_apices(c["apices"]), cone_lengths=lengths,
                     radius=float(np.abs(lengths).mean()), profile_points=None, sides=len(lengths),
                     profile_closed=bool(doc["generatrix"]["closed"]), normal_mode="bisector", plane_normals=None)
