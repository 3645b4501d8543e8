"""The 3D files of a fabrication run: ``tube.3dm`` (Rhino) and ``tube.glb`` (glTF 2.0).

Both show the tube at its built size (the fabrication scale): ``tube.3dm`` in millimetres
with the sheets as laid out (the drawings :func:`ctubes.fabrication.plan` made, never laid
out again), ``tube.glb`` in metres as glTF wants. The support structure of Appendix C is
in both: one planar patch mesh per gluing curve and the torsion-free beams of
``supports.obj``.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from ctubes.errors import InvalidInputError
from ctubes.fabrication.supports import axis_beams, edge_beams
from ctubes.io.scene import MeshPart
from ctubes.viz.palette import strip_color

__all__ = ["CAD_FORMATS", "check_cad_formats", "support_meshes", "write_cad_files"]

#: ``fabrication.formats`` entries written by :func:`write_cad_files`, and their file names.
CAD_FORMATS = {"3dm": "tube.3dm", "glb": "tube.glb"}
#: Box faces of the beams' eight corners (:func:`ctubes.fabrication.supports.edge_beams`), outward.
_BOX_FACES = np.array([(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)])


def check_cad_formats(formats) -> None:
    """Refuse ``3dm`` when rhino3dm is not installed (it is an optional extra), before any work.

    Raises
    ------
    InvalidInputError
        Naming ``fabrication.formats`` and how to install the missing package.
    """
    if "3dm" in formats and importlib.util.find_spec("rhino3dm") is None:
        raise InvalidInputError("fabrication.formats: '3dm' needs the rhino3dm package, which is not installed; "
                                "install it with `pip install 'ctubes[rhino]'` or leave '3dm' out")


def _boxes(name: str, boxes) -> MeshPart:
    B = np.asarray(boxes, dtype=float).reshape(-1, 8, 3)
    faces = (8 * np.arange(len(B))[:, None, None] + _BOX_FACES[None]).reshape(-1, 4)
    return MeshPart(name, B.reshape(-1, 3), faces)


def support_meshes(directrix, vertices, beam_width: float | None = None, beam_height: float | None = None):
    """The support structure of Appendix C as meshes (model units).

    Parameters
    ----------
    directrix : (M, 3) float array
    vertices : (M, N, 3) float array
    beam_width, beam_height : float, optional
        Beam cross-section in model units; without them only the patches.

    Returns
    -------
    list of MeshPart
        ``support <i>``: the planar quads ``X[j], G[j, i], G[j + 1, i], X[j + 1]`` between the
        directrix and gluing curve ``i`` (as in ``supports.obj``); then ``edge beams`` and
        ``axis beams`` (boxes of six quads).

    Examples
    --------
    >>> import ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("circle", 8), 21, closed=True)
    >>> tube = ctubes.build_tube(X, ctubes.regular_polygon(4, 0.2))
    >>> parts = support_meshes(tube.directrix, tube.vertices, 0.01, 0.02)
    >>> [p.name for p in parts][-3:], parts[0].faces.shape, parts[-1].faces.shape
    (['support 3', 'edge beams', 'axis beams'], (20, 4), (504, 4))
    """
    X = np.asarray(directrix, dtype=float)
    V = np.asarray(vertices, dtype=float)
    M, N = V.shape[:2]
    j = np.arange(M - 1)
    quads = np.stack([j, M + j, M + j + 1, j + 1], axis=1)  # X[j], G[j], G[j + 1], X[j + 1]
    parts = [MeshPart(f"support {i}", np.concatenate([X, V[:, i]]), quads) for i in range(N)]
    if beam_width is not None and beam_height is not None:
        if not (beam_width > 0 and beam_height > 0):
            raise InvalidInputError(f"beam_width, beam_height: expected positive, received {beam_width}, "
                                    f"{beam_height}")
        parts.append(_boxes("edge beams", edge_beams(X, V, beam_width, beam_height)))
        parts.append(_boxes("axis beams", axis_beams(X, V, beam_width, beam_height)))
    return parts


def write_cad_files(tubes, out_dir, options, scale: float, drawings, *, directrix_splines=None,
                    name: str = "ctubes", metrics: dict | None = None) -> dict:
    """Write ``tube.3dm`` and ``tube.glb`` as ``options.formats`` asks.

    Parameters
    ----------
    tubes : list of Tube or NetworkTube
    out_dir : Path
    options : FabricationOptions
    scale : float
        Drawing units per model unit (:func:`ctubes.fabrication.resolve_scale`).
    drawings : list of SheetDrawing
        The laid-out sheets.
    directrix_splines : list of (control_points (K, 3), closed) or None, optional
        Per tube; the directrix is then written as its exact NURBS curve.
    name : str
    metrics : dict, optional

    Returns
    -------
    dict
        Format (``3dm``, ``glb``) to the path written.
    """
    fmts = [f for f in CAD_FORMATS if f in options.formats]
    if not fmts:
        return {}
    check_cad_formats(fmts)
    out = Path(out_dir)
    beam = (options.beam_width / scale, options.beam_height / scale)
    supports = [support_meshes(tb.directrix, tb.vertices, *beam) for tb in tubes]
    one = len(tubes) == 1
    mm = scale * options.mm_per_unit  # millimetres per model unit
    files = {}
    if "3dm" in fmts:
        from ctubes.io.rhino import write_3dm  # imports rhino3dm, an optional extra

        files["3dm"] = out / CAD_FORMATS["3dm"]
        write_3dm(files["3dm"], tubes[0] if one else tubes, directrix_spline=directrix_splines and (
            directrix_splines[0] if one else directrix_splines), supports=supports[0] if one else supports,
            sheets=drawings, name=name, metrics=metrics, scale=mm, sheet_scale=options.mm_per_unit,
            strip_colors=strip_color, user_strings={"ctubes.scale": f"{scale!r} {options.units} per model unit"})
    if "glb" in fmts:
        from ctubes.io.gltf import write_glb

        files["glb"] = out / CAD_FORMATS["glb"]
        write_glb(files["glb"], tubes[0] if one else tubes, supports=supports[0] if one else supports,
                  scale=mm / 1000.0, strip_colors=strip_color, name=name)
    return files
