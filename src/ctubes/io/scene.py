"""What a 3D or CAD file shows of a tube: one quad mesh per strip, the gluing curves, extra meshes.

The Rhino (:mod:`ctubes.io.rhino`) and glTF (:mod:`ctubes.io.gltf`) writers share these
pure helpers, so both files split a tube into the same strips with the same vertex order.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

from ctubes.errors import InvalidInputError

__all__ = ["MeshPart", "as_mesh_parts", "as_tubes", "strip_colors_of", "strip_meshes", "triangulate"]


@dataclass(frozen=True)
class MeshPart:
    """A named mesh.

    Attributes
    ----------
    name : str
    points : (V, 3) float array
    faces : (F, 3) or (F, 4) int array
        Triangles or quads, indices into ``points``.
    """

    name: str
    points: np.ndarray
    faces: np.ndarray


def as_tubes(tube) -> list:
    """``tube`` (a Tube, a NetworkTube or a list of them) as a non-empty list."""
    tubes = [tube] if hasattr(tube, "vertices") else list(tube)
    if not tubes or not all(hasattr(t, "vertices") and hasattr(t, "directrix") and hasattr(t, "faces")
                            for t in tubes):
        raise InvalidInputError(f"tube: expected a ctubes.Tube, a NetworkTube or a non-empty list of them, "
                                f"received {type(tube).__name__}")
    return tubes


def strip_meshes(tube, scale: float = 1.0) -> list[MeshPart]:
    """One quad mesh per developable strip, named ``strip <s>``.

    Parameters
    ----------
    tube : Tube or NetworkTube
        Anything with ``vertices (M, N, 3)`` and ``faces() -> (quads, strip_of_face)``.
    scale : float
        Factor applied to the coordinates.

    Returns
    -------
    list of MeshPart
        Strip ``s`` holds the quads of ``tube.faces()`` whose strip id is ``s``, in that order and
        orientation, over only the vertices they use.

    Examples
    --------
    >>> import ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("circle", 8), 21, closed=True)
    >>> parts = strip_meshes(ctubes.build_tube(X, ctubes.regular_polygon(4, 0.2)))
    >>> len(parts), parts[0].name, parts[0].points.shape, parts[0].faces.shape
    (4, 'strip 0', (42, 3), (20, 4))
    """
    quads, strip_of = tube.faces()
    quads, strip_of = np.asarray(quads), np.asarray(strip_of)
    P = float(scale) * np.asarray(tube.vertices, dtype=float).reshape(-1, 3)
    parts = []
    for s in range(int(tube.num_strips)):
        F = quads[strip_of == s]
        used, local = np.unique(F, return_inverse=True)
        parts.append(MeshPart(f"strip {s}", P[used], local.reshape(F.shape).astype(np.int64)))
    return parts


def as_mesh_parts(meshes, what: str = "supports") -> list[MeshPart]:
    """Check caller-supplied meshes: MeshParts or ``(name, points, faces)`` triples.

    Raises
    ------
    InvalidInputError
        Naming ``what`` and the mesh at fault.
    """
    out = []
    for k, m in enumerate(meshes or ()):
        name, points, faces = (m.name, m.points, m.faces) if isinstance(m, MeshPart) else m
        P = np.asarray(points, dtype=float)
        F = np.asarray(faces)
        if P.ndim != 2 or P.shape[1] != 3:
            raise InvalidInputError(f"{what}[{k}] ({name}): expected points of shape (V, 3), received {P.shape}")
        if F.ndim != 2 or F.shape[1] not in (3, 4) or not np.issubdtype(F.dtype, np.integer):
            raise InvalidInputError(f"{what}[{k}] ({name}): expected integer faces of shape (F, 3) or (F, 4), "
                                    f"received {F.shape} {F.dtype}")
        if F.size and (F.min() < 0 or F.max() >= len(P)):
            raise InvalidInputError(f"{what}[{k}] ({name}): face indices must lie in [0, {len(P)}), received "
                                    f"[{F.min()}, {F.max()}]")
        out.append(MeshPart(str(name), P, F.astype(np.int64)))
    return out


def strip_colors_of(colors):
    """``s -> (r, g, b)`` (sRGB 0-255) from a callable, a sequence of colours (cycled) or None.

    None spreads hues around the colour wheel by the golden angle, so neighbouring strips
    differ; the runs pass :func:`ctubes.viz.palette.strip_color` instead (the viz layer sits
    above io, so it is handed in rather than imported).

    >>> strip_colors_of([(1, 2, 3)])(5), len(strip_colors_of(None)(0))
    ((1, 2, 3), 3)
    """
    if callable(colors):
        return lambda s: tuple(int(c) for c in colors(s))[:3]
    if colors is not None:
        table = [tuple(int(c) for c in rgb)[:3] for rgb in colors]
        if not table or any(len(c) != 3 or min(c) < 0 or max(c) > 255 for c in table):
            raise InvalidInputError(f"strip_colors: expected (r, g, b) triples of 0-255, received {colors!r}")
        return lambda s: table[int(s) % len(table)]

    def wheel(s):
        r, g, b = colorsys.hsv_to_rgb((0.58 + 0.381966 * int(s)) % 1.0, 0.45, 0.85)
        return round(255 * r), round(255 * g), round(255 * b)

    return wheel


def triangulate(faces) -> np.ndarray:
    """Quads ``(a, b, c, d)`` as the triangles ``(a, b, c), (a, c, d)``; triangles unchanged.

    >>> triangulate(np.array([[0, 1, 2, 3]])).tolist()
    [[0, 1, 2], [0, 2, 3]]
    """
    F = np.asarray(faces)
    if F.shape[1] == 3:
        return F
    return np.stack([F[:, [0, 1, 2]], F[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
