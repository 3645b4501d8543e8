"""OBJ and PLY export of tubes: quads grouped by strip.

Any swept tube works: a polygon tube (:class:`ctubes.core.tube.Tube`) or a line-network tube, whose
strips follow its ``generatrix_edges`` (:mod:`ctubes.core.faces` builds the quads for both).
"""

from __future__ import annotations

import numpy as np

from ctubes.core.faces import edge_faces, edges_of, strip_edges
from ctubes.errors import InvalidInputError
from ctubes.io.atomic import atomic_write

__all__ = ["format_float", "obj_lines", "read_obj_groups", "tube_mesh", "write_obj", "write_ply"]


def tube_mesh(tube, closed_generatrix: bool | None = None, caps: bool = False):
    """Mesh arrays of a tube.

    Parameters
    ----------
    tube : Tube, NetworkTube or (M, N, 3) float array
        Anything with ``vertices`` and ``generatrix_edges``, or the vertices of a polygon tube.
    closed_generatrix : bool, optional
        Required when ``tube`` is an array; for a Tube it overrides ``tube.closed_generatrix``.
    caps : bool
        Add the first and last cross-sections as polygons (closed polygon generatrix only),
        oriented like the strips.

    Returns
    -------
    points : (M * N, 3) float array
    faces : list of int tuples
        Quads grouped by strip, then the caps.
    groups : list of (name, start, stop)
        Face ranges, one per strip (``strip_0`` ...) and ``caps``.
    """
    vertices, edges, closed = _unpack(tube, closed_generatrix)
    M, N, _ = vertices.shape
    quads, strip_of = edge_faces(M, N, edges)
    faces = [tuple(int(v) for v in q) for q in quads]
    groups = []
    for s in range(int(strip_of.max()) + 1):
        idx = np.flatnonzero(strip_of == s)
        groups.append((f"strip_{s}", int(idx[0]), int(idx[-1]) + 1))
    if caps and closed:
        start = len(faces)
        faces.append(tuple(int(i) for i in range(N - 1, -1, -1)))
        faces.append(tuple(int((M - 1) * N + i) for i in range(N)))
        groups.append(("caps", start, len(faces)))
    return vertices.reshape(-1, 3), faces, groups


def format_float(c, precision: int | None = None) -> str:
    """``c`` as text: the shortest string that reads back to the same float (``repr``), or ``precision`` digits.

    Full precision keeps the planarity of the quads (1e-10) in the files: 12 digits move a vertex by up
    to 5e-13 of its size, enough to show 5e-10 on small quads.

    >>> format_float(0.1 + 0.2), format_float(2.0), format_float(1 / 3, 4)
    ('0.30000000000000004', '2.0', '0.3333')
    """
    return repr(float(c)) if precision is None else f"{float(c):.{precision}g}"


def write_obj(path, tube, closed_generatrix: bool | None = None, directrix=None, caps: bool = False,
              precision: int | None = None) -> None:
    """Write a tube as an OBJ file: one group per strip, optional directrix polyline and end caps.

    Parameters
    ----------
    path : str or Path
    tube : Tube or (M, N, 3) float array
    closed_generatrix : bool, optional
        Required when ``tube`` is an array.
    directrix : (M, 3) float array or bool, optional
        Written as an ``l`` polyline in group ``directrix``; True takes the Tube's.
    caps : bool
    precision : int, optional
        Significant digits of the coordinates; default full precision (:func:`format_float`).
    """
    points, faces, groups = tube_mesh(tube, closed_generatrix, caps)
    if directrix is True:
        directrix = tube.directrix
    num_strips = sum(g[0].startswith("strip") for g in groups)
    header = ["# ctubes C-tube: one group per developable strip", f"# strips {num_strips}"]
    lines = obj_lines(points, faces, groups, header, None if directrix is False else directrix, precision)
    with atomic_write(path) as f:
        f.write("\n".join(lines) + "\n")


def obj_lines(points, faces, groups, header: list[str], directrix=None, precision: int | None = None) -> list[str]:
    """The lines of an OBJ file: ``header`` comments, vertices, one ``g`` group of faces per range in ``groups``
    (``(name, start, stop)``, as from :func:`tube_mesh`) and, if given, the ``(M, 3)`` directrix as an ``l``
    polyline in group ``directrix``."""
    lines = list(header)
    lines += ["v " + " ".join(format_float(c, precision) for c in p) for p in points]
    for name, a, b in groups:
        lines.append(f"g {name}")
        lines += ["f " + " ".join(str(int(v) + 1) for v in faces[k]) for k in range(a, b)]
    if directrix is not None:
        X = np.asarray(directrix, dtype=float)
        base = len(points)
        lines += ["v " + " ".join(format_float(c, precision) for c in p) for p in X]
        lines.append("g directrix")
        lines.append("l " + " ".join(str(base + k + 1) for k in range(len(X))))
    return lines


def write_ply(path, tube, closed_generatrix: bool | None = None, caps: bool = False) -> None:
    """Write a tube as an ASCII PLY file with a per-face ``strip`` property (-1 for caps); floats at full precision."""
    points, faces, groups = tube_mesh(tube, closed_generatrix, caps)
    strip_id = np.full(len(faces), -1, dtype=int)
    for s, (name, a, b) in enumerate(groups):
        if name.startswith("strip"):
            strip_id[a:b] = s
    header = ["ply", "format ascii 1.0", "comment ctubes C-tube", f"element vertex {len(points)}",
              "property double x", "property double y", "property double z", f"element face {len(faces)}",
              "property list uchar int vertex_indices", "property int strip", "end_header"]
    body = [" ".join(format_float(c) for c in p) for p in points]
    body += [f"{len(fc)} " + " ".join(map(str, fc)) + f" {sid}" for fc, sid in zip(faces, strip_id, strict=True)]
    with atomic_write(path) as f:
        f.write("\n".join(header + body) + "\n")


def read_obj_groups(path) -> tuple[np.ndarray, dict[str, list[tuple[int, ...]]]]:
    """Read back an OBJ written by :func:`write_obj`: points and faces (0-based) by group."""
    points, groups, current = [], {}, None
    with open(path, encoding="utf-8") as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                points.append([float(v) for v in parts[1:4]])
            elif parts[0] == "g":
                current = parts[1] if len(parts) > 1 else ""
                groups.setdefault(current, [])
            elif parts[0] == "f":
                groups.setdefault(current, []).append(tuple(int(p.split("/")[0]) - 1 for p in parts[1:]))
    return np.array(points), groups


def _unpack(tube, closed_generatrix):
    """``(vertices, generatrix edges, closed polygon?)`` of a tube or of an (M, N, 3) array."""
    if hasattr(tube, "vertices"):
        V = np.asarray(tube.vertices, dtype=float)
        if not hasattr(tube, "closed_generatrix"):  # a line network: its graph's edges, never capped
            return V, edges_of(tube), False
        closed = bool(tube.closed_generatrix if closed_generatrix is None else closed_generatrix)
        return V, strip_edges(V.shape[1], closed), closed
    V = np.asarray(tube, dtype=float)
    if V.ndim != 3 or V.shape[2] != 3:
        raise InvalidInputError(f"tube: expected a Tube or an (M, N, 3) array, received shape {V.shape}")
    if closed_generatrix is None:
        raise InvalidInputError("closed_generatrix: required when the tube is given as an array")
    return V, strip_edges(V.shape[1], bool(closed_generatrix)), bool(closed_generatrix)
