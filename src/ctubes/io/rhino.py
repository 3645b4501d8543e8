"""Rhino ``.3dm`` export through McNeel's ``rhino3dm`` (openNURBS; MIT licence, optional extra ``ctubes[rhino]``).

The file holds, in millimetres:

- layer ``directrix``: the directrix as the exact cubic NURBS curve of its spline (eq. (4),
  :mod:`ctubes.io.nurbs`), or as a polyline when no spline is given;
- layer ``gluing curves``: one polyline per gluing curve ``G_i``;
- layer ``strips`` with one child layer ``strip <s>`` per developable strip, in the strip's
  colour (the callers pass :func:`ctubes.viz.palette.strip_color`), each holding that strip as a quad mesh;
- layer ``supports``: the support meshes handed in (Appendix C);
- layer ``flat`` with the child layers ``sheets`` (sheet borders), ``cut`` (closed polylines of
  the part outlines, circles for holes, open polylines for zipper slits), ``score`` (fold lines, in
  its child layers ``mountain`` and ``valley``), ``engrave`` (ticks) and ``labels`` (text dots): the
  sheets laid side by side in the plane z = 0, below the tube;
- document user strings: ``ctubes.name``, ``ctubes.units``, ``ctubes.metrics`` (JSON) and
  ``ctubes.metric.<key>`` for every scalar metric.

Several tubes (a network) get one parent layer ``tube <k>`` each over their directrix, gluing
curves, strips and supports.
"""

from __future__ import annotations

import base64
import json
import math

import numpy as np

from ctubes.errors import InvalidInputError
from ctubes.io.atomic import atomic_write_bytes
from ctubes.io.nurbs import DirectrixNurbs, directrix_nurbs
from ctubes.io.scene import as_mesh_parts, as_tubes, strip_colors_of, strip_meshes

__all__ = ["FLAT_LAYERS", "FOLD_KINDS", "RHINO_FILE_VERSION", "write_3dm"]

#: 3dm archive version written: Rhino 7 and every later Rhino read it.
RHINO_FILE_VERSION = 7
#: Child layers of ``flat``, in order.
FLAT_LAYERS = ("sheets", "cut", "score", "engrave", "labels")
#: Child layers of ``flat::score``: the fold lines of each kind, as seen on the drawn face (the sheet drawings'
#: ``score_kinds``; the SVG's ``score_mountain`` and ``score_valley`` layers).
FOLD_KINDS = ("mountain", "valley")
_LAYER_COLORS = {"directrix": (20, 20, 20), "gluing curves": (60, 60, 60), "supports": (150, 150, 150),
                 "flat": (0, 0, 0), "sheets": (170, 170, 170), "cut": (255, 0, 0), "score": (0, 0, 255),
                 "engrave": (0, 0, 0), "labels": (0, 0, 0), "strips": (90, 150, 205)}


def _rhino():
    try:
        import rhino3dm  # optional: a compiled library not every platform has wheels for
    except ImportError:
        raise InvalidInputError("fabrication.formats: '3dm' needs the rhino3dm package; install it with "
                                "`pip install 'ctubes[rhino]'` (or `pip install rhino3dm`)") from None
    return rhino3dm


class _Doc:
    """A File3dm with helpers to add layers and objects by layer name."""

    def __init__(self, r):
        self.r = r
        self.model = r.File3dm()
        self.model.Settings.ModelUnitSystem = r.UnitSystem.Millimeters
        self.counts: dict[str, int] = {}

    def layer(self, name: str, color=(0, 0, 0), parent: int | None = None) -> int:
        L = self.r.Layer()
        L.Name = name
        L.Color = (*(int(c) for c in color), 255)
        if parent is not None:
            L.ParentLayerId = self.model.Layers[parent].Id
        return self.model.Layers.Add(L)

    def attributes(self, layer: int, name: str = ""):
        a = self.r.ObjectAttributes()
        a.LayerIndex = layer
        if name:
            a.Name = name
        return a

    def _count(self, kind: str) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1

    def polyline(self, points, layer: int, name: str = "", closed: bool = False) -> None:
        P = np.asarray(points, dtype=float)
        if P.shape[1] == 2:
            P = np.column_stack([P, np.zeros(len(P))])
        if len(P) == 2 and not closed:
            self.model.Objects.AddLine(self.r.Point3d(*P[0]), self.r.Point3d(*P[1]), self.attributes(layer, name))
            self._count("lines")
            return
        pts = self.r.Point3dList()
        for p in (np.vstack([P, P[:1]]) if closed else P):
            pts.Add(*(float(c) for c in p))
        self.model.Objects.AddPolyline(pts, self.attributes(layer, name))
        self._count("closed_polylines" if closed else "polylines")

    def mesh(self, points, faces, layer: int, name: str) -> None:
        m = self.r.Mesh()
        for p in np.asarray(points, dtype=float):
            m.Vertices.Add(float(p[0]), float(p[1]), float(p[2]))
        for f in np.asarray(faces):
            m.Faces.AddFace(*(int(v) for v in f))
        self.model.Objects.AddMesh(m, self.attributes(layer, name))
        self._count("meshes")

    def nurbs(self, curve: DirectrixNurbs, layer: int, name: str) -> None:
        n = len(curve.points)
        c = self.r.NurbsCurve(3, False, curve.degree + 1, n)
        for i, p in enumerate(curve.points):
            c.Points[i] = self.r.Point4d(float(p[0]), float(p[1]), float(p[2]), 1.0)
        for i, k in enumerate(curve.rhino_knots):
            c.Knots[i] = float(k)
        if not c.IsValid:
            raise InvalidInputError(f"directrix_spline: the NURBS curve of {name!r} is not valid in openNURBS")
        self.model.Objects.AddCurve(c, self.attributes(layer, name))
        self._count("nurbs_curves")

    def circle(self, x: float, y: float, radius: float, layer: int) -> None:
        self.model.Objects.AddCircle(self.r.Circle(self.r.Point3d(x, y, 0.0), radius), self.attributes(layer))
        self._count("circles")

    def text_dot(self, text: str, x: float, y: float, layer: int) -> None:
        self.model.Objects.AddTextDot(text, self.r.Point3d(x, y, 0.0), self.attributes(layer))
        self._count("text_dots")

    def encode(self) -> bytes:
        options = self.r.File3dmWriteOptions()
        options.Version = RHINO_FILE_VERSION
        return base64.b64decode(self.model.Encode(options))


def _splines(directrix_spline, num_tubes: int) -> list:
    if directrix_spline is None:
        return [None] * num_tubes
    items = [directrix_spline] if num_tubes == 1 or isinstance(directrix_spline, DirectrixNurbs) or (
        isinstance(directrix_spline, tuple) and len(directrix_spline) == 2
        and isinstance(directrix_spline[1], (bool, np.bool_))) else list(directrix_spline)
    if len(items) != num_tubes:
        raise InvalidInputError(f"directrix_spline: expected one spline per tube ({num_tubes}), received "
                                f"{len(items)}")
    return items


def _supports_per_tube(supports, num_tubes: int) -> list[list]:
    supports = list(supports or ())
    if num_tubes == 1:
        return [as_mesh_parts(supports)]
    if not supports:
        return [[] for _ in range(num_tubes)]
    if len(supports) != num_tubes:
        raise InvalidInputError(f"supports: with {num_tubes} tubes, expected one sequence of meshes per tube, "
                                f"received {len(supports)} entries")
    return [as_mesh_parts(s, f"supports[{t}]") for t, s in enumerate(supports)]


def _as_nurbs(spline, scale: float) -> DirectrixNurbs | None:
    if spline is None:
        return None
    if isinstance(spline, DirectrixNurbs):
        return DirectrixNurbs(spline.knots, scale * spline.points, spline.closed, spline.degree)
    try:
        control_points, closed = spline
    except (TypeError, ValueError):
        raise InvalidInputError("directrix_spline: expected (control_points (K, 3), closed) or a DirectrixNurbs, "
                                f"received {type(spline).__name__}") from None
    return directrix_nurbs(control_points, bool(closed), scale=scale)


def _user_strings(doc: _Doc, name: str, metrics: dict | None, extra: dict | None) -> None:
    strings = doc.model.Strings
    strings["ctubes.name"] = str(name)
    strings["ctubes.units"] = "mm"
    if metrics:
        strings["ctubes.metrics"] = json.dumps(metrics, sort_keys=True, default=_plain)
        for key, value in metrics.items():
            value = _plain(value)
            if value is None or isinstance(value, (bool, int, float, str)):  # nested values stay in the JSON only
                strings[f"ctubes.metric.{key}"] = repr(value) if isinstance(value, float) else str(value)
    for key, value in (extra or {}).items():
        strings[str(key)] = str(value)


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value.tolist() if isinstance(value, np.ndarray) else value


def _write_tube(doc: _Doc, tube, spline: DirectrixNurbs | None, supports, scale: float, parent: int | None,
                tube_name: str, color_of) -> None:
    lay = {k: doc.layer(k, _LAYER_COLORS[k], parent) for k in ("directrix", "gluing curves", "strips", "supports")}
    if spline is not None:
        doc.nurbs(spline, lay["directrix"], f"{tube_name}directrix")
    else:
        doc.polyline(scale * np.asarray(tube.directrix, dtype=float), lay["directrix"], f"{tube_name}directrix")
    for i, G in enumerate(np.asarray(tube.vertices, dtype=float).transpose(1, 0, 2)):
        doc.polyline(scale * G, lay["gluing curves"], f"{tube_name}gluing curve {i}")
    for s, part in enumerate(strip_meshes(tube, scale)):
        layer = doc.layer(part.name, color_of(s), lay["strips"])
        doc.mesh(part.points, part.faces, layer, f"{tube_name}{part.name}")
    for part in supports:
        doc.mesh(scale * part.points, part.faces, lay["supports"], f"{tube_name}{part.name}")


def _write_sheets(doc: _Doc, sheets, sheet_scale: float, origin) -> None:
    top = doc.layer("flat", _LAYER_COLORS["flat"])
    lay = {k: doc.layer(k, _LAYER_COLORS[k], top) for k in FLAT_LAYERS}
    # A child layer per kind of fold, as the SVG's score_mountain / score_valley layers (DXF's SCORE_*).
    lay.update({kind: doc.layer(kind, _LAYER_COLORS["score"], lay["score"]) for kind in FOLD_KINDS})
    gap = 0.1 * max((sh.height for sh in sheets), default=0.0) * sheet_scale
    x0, y_top = float(origin[0]), float(origin[1]) - gap
    for sh in sheets:
        w, h = sheet_scale * sh.width, sheet_scale * sh.height
        off = np.array([x0, y_top - h])

        def place(P, off=off):
            return off + sheet_scale * np.asarray(P, dtype=float).reshape(-1, 2)

        doc.polyline(place([[0, 0], [sh.width, 0], [sh.width, sh.height], [0, sh.height]]), lay["sheets"],
                     f"sheet {sh.index + 1}", closed=True)
        for P in sh.outlines:
            doc.polyline(place(P), lay["cut"], closed=True)
        for x, y, radius in sh.circles:
            cx, cy = place([x, y])[0]
            doc.circle(float(cx), float(cy), sheet_scale * float(radius), lay["cut"])
        for P in sh.cut_lines:
            doc.polyline(place(P), lay["cut"])
        kinds = list(sh.score_kinds) + ["valley"] * (len(sh.score) - len(sh.score_kinds))  # as drawing.score_lines
        for P, kind in zip(sh.score, kinds, strict=True):
            doc.polyline(place(P), lay[kind], f"{kind} fold")
        for P in sh.engrave:
            doc.polyline(place(P), lay["engrave"])
        for t in sh.texts:
            x, y = place([t.x, t.y])[0]
            doc.text_dot(t.text, float(x), float(y), lay["labels"])
        x0 += w + gap


def write_3dm(path, tube, *, directrix_spline=None, supports=(), sheets=(), name: str = "ctubes",
              metrics: dict | None = None, user_strings: dict | None = None, scale: float = 1.0,
              sheet_scale: float = 1.0, strip_colors=None) -> dict:
    """Write a tube (and its flat parts) as a Rhino ``.3dm`` file in millimetres, atomically.

    Parameters
    ----------
    path : str or Path
    tube : Tube, NetworkTube or list of them
        Several tubes (a network) each get a parent layer ``tube <k>``.
    directrix_spline : (control_points (K, 3), closed) or DirectrixNurbs, or a list of them per tube, optional
        The spline the directrix samples (model units); written as its exact NURBS curve.
        Without it the directrix is written as a polyline through its samples.
    supports : sequence of MeshPart or (name, points (V, 3), faces (F, 3 or 4))
        Support meshes (Appendix C) in model units; with several tubes, one such sequence per tube.
    sheets : sequence of SheetDrawing
        Flat parts as laid out by :func:`ctubes.fabrication.plan` (``drawings``), in drawing units.
    name : str
        The design's name, stored as user string ``ctubes.name``.
    metrics : dict, optional
        Stored as JSON in ``ctubes.metrics`` and key by key in ``ctubes.metric.<key>``.
    user_strings : dict, optional
        More document user strings.
    scale : float
        Millimetres per model unit for the 3D geometry.
    sheet_scale : float
        Millimetres per drawing unit of ``sheets``.
    strip_colors : callable or sequence of (r, g, b), optional
        sRGB 0-255 colour of strip ``s`` (``strip_colors(s)`` or ``strip_colors[s % len]``); default
        hues spread around the colour wheel.

    Returns
    -------
    dict
        Object counts by kind (``nurbs_curves``, ``polylines``, ``closed_polylines``, ``lines``,
        ``meshes``, ``circles``, ``text_dots``) and ``layers``.

    Raises
    ------
    InvalidInputError
        rhino3dm is missing, or an argument has the wrong shape.
    """
    r = _rhino()
    tubes = as_tubes(tube)
    for label, value in (("scale", scale), ("sheet_scale", sheet_scale)):
        if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value) and value > 0):
            raise InvalidInputError(f"{label}: expected a positive millimetre factor, received {value!r}")
    scale, sheet_scale = float(scale), float(sheet_scale)
    splines = [_as_nurbs(s, scale) for s in _splines(directrix_spline, len(tubes))]
    support_parts = _supports_per_tube(supports, len(tubes))
    color_of = strip_colors_of(strip_colors)
    doc = _Doc(r)
    for t, (tb, spline, parts) in enumerate(zip(tubes, splines, support_parts, strict=True)):
        parent = doc.layer(f"tube {t + 1}", (0, 0, 0)) if len(tubes) > 1 else None
        _write_tube(doc, tb, spline, parts, scale, parent, f"tube {t + 1} " if len(tubes) > 1 else "", color_of)
    if sheets:
        lows = [scale * np.asarray(tb.vertices, dtype=float).reshape(-1, 3).min(axis=0) for tb in tubes]
        _write_sheets(doc, list(sheets), sheet_scale, np.min(lows, axis=0)[:2])
    _user_strings(doc, name, metrics, user_strings)
    atomic_write_bytes(path, doc.encode())
    return {**doc.counts, "layers": len(doc.model.Layers)}
