"""glTF 2.0 binary (``.glb``) export through trimesh, for Blender, three.js and the web.

One mesh per developable strip with its own PBR material (the strip's colour, double-sided),
the directrix as a line primitive, and the support meshes (Appendix C) with a grey material.
glTF is y-up and in metres: a model's z axis becomes glTF's y axis, ``(x, y, z) -> (x, z, -y)``,
so Blender's importer (which turns y-up back into z-up) shows the tube standing as designed;
``scale`` gives metres per model unit.
"""

from __future__ import annotations

import math

import numpy as np

from ctubes.errors import InvalidInputError
from ctubes.io.atomic import atomic_write_bytes
from ctubes.io.scene import as_mesh_parts, as_tubes, strip_colors_of, strip_meshes, triangulate

__all__ = ["SUPPORT_COLOR", "from_gltf_axes", "to_gltf_axes", "write_glb"]

#: sRGB 0-255 colour of the support meshes.
SUPPORT_COLOR = (160, 160, 160)
#: Model (z-up) to glTF (y-up) axes: a rotation, so lengths and orientation are kept.
_Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def to_gltf_axes(points) -> np.ndarray:
    """Model coordinates (z up) to glTF's (y up): ``(x, y, z) -> (x, z, -y)``.

    >>> to_gltf_axes([[1.0, 2.0, 3.0]]).tolist()
    [[1.0, 3.0, -2.0]]
    """
    return np.asarray(points, dtype=float) @ _Z_UP_TO_Y_UP.T


def from_gltf_axes(points) -> np.ndarray:
    """Inverse of :func:`to_gltf_axes`.

    >>> from_gltf_axes(to_gltf_axes([[1.0, 2.0, 3.0]])).tolist()
    [[1.0, 2.0, 3.0]]
    """
    return np.asarray(points, dtype=float) @ _Z_UP_TO_Y_UP


def _trimesh():
    # imported on use: only a .glb needs it, and it costs start-up time
    import trimesh
    import trimesh.visual.material

    return trimesh


def _material(name: str, rgb):
    return _trimesh().visual.material.PBRMaterial(name=name, baseColorFactor=[*(int(c) for c in rgb), 255],
                                                  metallicFactor=0.0, roughnessFactor=0.8, doubleSided=True)


def _mesh(points, faces, name: str, rgb):
    trimesh = _trimesh()
    # process=False keeps every vertex and its order: the file matches the tube vertex for vertex
    mesh = trimesh.Trimesh(vertices=to_gltf_axes(points), faces=triangulate(faces), process=False)
    mesh.visual = trimesh.visual.TextureVisuals(material=_material(name, rgb))
    return mesh


def write_glb(path, tube, *, supports=(), scale: float = 1.0, strip_colors=None, name: str = "ctubes",
              directrix: bool = True) -> dict:
    """Write a tube as a binary glTF 2.0 file, atomically.

    Parameters
    ----------
    path : str or Path
    tube : Tube, NetworkTube or list of them
        Several tubes prefix their node names with ``tube <k> ``.
    supports : sequence of MeshPart or (name, points (V, 3), faces (F, 3 or 4))
        Support meshes in model units; with several tubes, one such sequence per tube.
    scale : float
        Metres per model unit.
    strip_colors : callable or sequence of (r, g, b), optional
        See :func:`ctubes.io.scene.strip_colors_of`.
    name : str
        Stored in the scene's ``extras`` as ``name``.
    directrix : bool
        Add each directrix as a line.

    Returns
    -------
    dict
        ``meshes`` (strips and supports), ``materials``, ``lines``.

    Raises
    ------
    InvalidInputError
        A bad argument, named.
    """
    trimesh = _trimesh()
    tubes = as_tubes(tube)
    if not (isinstance(scale, (int, float, np.integer, np.floating)) and math.isfinite(scale) and scale > 0):
        raise InvalidInputError(f"scale: expected a positive number of metres per model unit, received {scale!r}")
    supports = list(supports or ())
    if len(tubes) > 1 and supports and len(supports) != len(tubes):
        raise InvalidInputError(f"supports: with {len(tubes)} tubes, expected one sequence of meshes per tube, "
                                f"received {len(supports)} entries")
    per_tube = [supports] if len(tubes) == 1 else (supports or [[] for _ in tubes])
    color_of = strip_colors_of(strip_colors)
    scene = trimesh.Scene()
    scene.metadata["name"] = str(name)
    counts = {"meshes": 0, "materials": 0, "lines": 0}
    for t, (tb, sup) in enumerate(zip(tubes, per_tube, strict=True)):
        prefix = f"tube {t + 1} " if len(tubes) > 1 else ""
        for s, part in enumerate(strip_meshes(tb, scale)):
            label = prefix + part.name
            scene.add_geometry(_mesh(part.points, part.faces, label, color_of(s)), node_name=label, geom_name=label)
            counts["meshes"] += 1
            counts["materials"] += 1
        for part in as_mesh_parts(sup, "supports" if len(tubes) == 1 else f"supports[{t}]"):
            label = prefix + part.name
            scene.add_geometry(_mesh(scale * part.points, part.faces, label, SUPPORT_COLOR), node_name=label,
                               geom_name=label)
            counts["meshes"] += 1
            counts["materials"] += 1
        if directrix:
            label = prefix + "directrix"
            line = trimesh.load_path(to_gltf_axes(scale * np.asarray(tb.directrix, dtype=float)))
            scene.add_geometry(line, node_name=label, geom_name=label)
            counts["lines"] += 1
    atomic_write_bytes(path, scene.export(file_type="glb"))
    return counts
