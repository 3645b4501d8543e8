"""The 3D scene of the explorer page: strip meshes, the directrix, control points, their gizmos, lights, camera.

Each update replaces vertex buffers in place when the topology is unchanged (same M, strip count, culling),
so the page keeps its geometry objects and only uploads new vertices.
"""

from __future__ import annotations

import numpy as np

from ctubes.core.faces import edge_strips, strip_edges, strip_triangles
from ctubes.errors import InvalidInputError
from ctubes.viz.palette import strip_color

__all__ = ["DIRECTRIX_DRAW_SEGMENTS", "LIGHTING", "TubeScene", "drawn_polyline", "faces_point_inward",
           "strip_buffers", "strip_side"]

#: The page's lighting presets (see :meth:`TubeScene.set_lighting`).
LIGHTING = ("fast", "studio")
#: Most segments drawn for the directrix: a smooth curve needs no more on screen, and every drawn segment
#: costs the page (at M = 2000 the full polyline took ~40 ms a frame in software WebGL).
DIRECTRIX_DRAW_SEGMENTS = 256


def strip_buffers(vertices: np.ndarray, closed_generatrix: bool, edges=None) -> list[np.ndarray]:
    """Per-strip vertex buffers ``(2M, 3)`` float32: rung ``j`` is rows ``2j`` (curve u) and ``2j + 1`` (curve v).

    Strip ``s`` lies between gluing curves ``(u, v) = edges[s]`` (a tube's ``generatrix_edges``), or
    ``(s, s + 1)`` around the generatrix when ``edges`` is None; :func:`ctubes.core.faces.strip_triangles`
    triangulates each buffer.

    >>> V = np.zeros((4, 3, 3))
    >>> [b.shape for b in strip_buffers(V, True)]
    [(8, 3), (8, 3), (8, 3)]
    """
    if edges is None:
        edges = strip_edges(np.shape(vertices)[1], closed_generatrix)
    strips = edge_strips(vertices, edges)
    return list(strips.reshape(len(strips), -1, 3).astype(np.float32))


def faces_point_inward(vertices: np.ndarray, directrix: np.ndarray) -> bool:
    """Whether the triangles of :func:`ctubes.core.faces.strip_triangles` face the directrix (normals inward)."""
    V = np.asarray(vertices, dtype=float)
    A, B, C = V[:-1], V[:-1, np.r_[1:V.shape[1], 0]], V[1:, np.r_[1:V.shape[1], 0]]  # a, b, c of each quad
    normal = np.cross(B - A, C - A)
    outward = (A + B + C) / 3 - np.asarray(directrix, dtype=float)[:-1, None]
    return float(np.sum(normal * outward)) < 0.0


def strip_side(tube) -> str:
    """``"front"`` when the tube is closed all round (no view of its inside); else ``"double"``.

    Culling the inside halves the triangles the page rasterizes, which is most of a frame's cost at
    M = 2000 when the browser has no GPU.
    """
    return "front" if tube.closed_generatrix and tube.closed_directrix else "double"


def drawn_polyline(points: np.ndarray, max_segments: int) -> np.ndarray:
    """Every k-th point of a polyline (first and last kept) so that at most ``max_segments`` segments are drawn.

    >>> len(drawn_polyline(np.zeros((11, 3)), 4))
    5
    """
    P = np.asarray(points, dtype=np.float32)
    step = max(1, -(-(len(P) - 1) // max_segments))
    index = np.arange(0, len(P), step)
    if index[-1] != len(P) - 1:
        index = np.append(index, len(P) - 1)
    return P[index]


class TubeScene:
    """The scene objects of one page and their updates.

    Parameters
    ----------
    scene : viser.SceneApi
    size : float
        The design's extent; gizmos and points are drawn in proportion to it.
    echo : EchoGuard
        Set while gizmo positions are written, so their handlers ignore the echo.
    on_gizmo : callable ``(k, event)``
        Called (on viser's event loop) for every event of control point ``k``'s gizmo.
    """

    def __init__(self, scene, size: float, echo, on_gizmo):
        self.scene = scene
        self.size = float(size)
        self.echo = echo
        self.on_gizmo = on_gizmo
        self.strip_handles = []
        self.topology = None
        self.directrix_handle = None
        self.points_handle = None
        self.gizmos = []
        self.handles_visible = True
        self.hemisphere = None
        scene.set_up_direction("+z")
        # Shadows cost a second render pass per frame and add nothing to judging a tube's shape.
        scene.configure_default_lights(True, cast_shadow=False)

    def set_lighting(self, name: str) -> None:
        """``fast``: default lights plus a hemisphere light; ``studio``: viser's image-based (HDRI) lighting.

        The HDRI costs about 40 % of each frame when the browser renders WebGL in software (no GPU).
        """
        if name not in LIGHTING:
            raise InvalidInputError(f"lighting: expected one of {sorted(LIGHTING)}, received {name!r}")
        if name == "studio":
            self.scene.configure_environment_map("warehouse")
            if self.hemisphere is not None:
                self.hemisphere.remove()
                self.hemisphere = None
        else:
            self.scene.configure_environment_map(None)
            if self.hemisphere is None:
                self.hemisphere = self.scene.add_light_hemisphere(
                    "/lights/hemisphere", sky_color=(255, 255, 255), ground_color=(90, 90, 100), intensity=1.5)

    def set_handles_visible(self, visible: bool) -> None:
        self.handles_visible = bool(visible)
        for g in self.gizmos:
            g.visible = self.handles_visible

    def update(self, tube, control_points, dragging: int | None) -> None:
        """The strips, directrix and control points of ``tube``; gizmo ``dragging`` is left where the mouse is."""
        self.update_meshes(tube)
        self.update_directrix(tube, control_points, dragging)

    def update_meshes(self, tube) -> None:
        buffers = strip_buffers(tube.vertices, tube.closed_generatrix, tube.generatrix_edges)
        side = strip_side(tube)
        flip = side == "front" and faces_point_inward(tube.vertices, tube.directrix)
        topology = (tube.M, len(buffers), side, flip)
        if topology == self.topology:
            for handle, buf in zip(self.strip_handles, buffers, strict=True):
                handle.vertices = buf
            return
        for handle in self.strip_handles:
            handle.remove()
        faces = strip_triangles(tube.M, flip)
        self.strip_handles = [
            self.scene.add_mesh_simple(f"/tube/strip_{s}", buf, faces, color=strip_color(s), side=side,
                                       flat_shading=False, cast_shadow=False, receive_shadow=False)
            for s, buf in enumerate(buffers)]
        self.topology = topology

    def update_directrix(self, tube, control_points, dragging: int | None = None) -> None:
        X = drawn_polyline(tube.directrix, DIRECTRIX_DRAW_SEGMENTS)
        segments = np.stack([X[:-1], X[1:]], axis=1)
        Q = np.asarray(control_points, dtype=np.float32)
        # Same sizes: replace the buffers in place (the page keeps its geometry objects); else re-create.
        if self.directrix_handle is not None and self.directrix_handle.points.shape == segments.shape:
            self.directrix_handle.points = segments
        else:
            self.directrix_handle = self.scene.add_line_segments(
                "/directrix", segments, (40, 40, 40), thickness=2.0, thickness_units="screen")
        if self.points_handle is not None and self.points_handle.points.shape == Q.shape:
            self.points_handle.points = Q
        else:
            self.points_handle = self.scene.add_point_cloud(
                "/control_points", Q, (220, 30, 30), point_size=0.012 * self.size, point_shape="circle",
                precision="float32")
        if len(self.gizmos) != len(Q):
            for g in self.gizmos:
                g.remove()
            self.gizmos = [self._add_gizmo(k, q) for k, q in enumerate(Q)]
            return
        with self.echo:
            for k, (g, q) in enumerate(zip(self.gizmos, Q, strict=True)):
                if k != dragging:
                    g.position = tuple(float(v) for v in q)

    def _add_gizmo(self, k: int, q):
        g = self.scene.add_transform_controls(
            f"/handles/q{k}", scale=0.05 * self.size, disable_rotations=True, disable_sliders=True,
            depth_test=False, opacity=0.8,
            position=tuple(float(v) for v in q), visible=self.handles_visible)

        @g.on_update
        async def _(event):
            self.on_gizmo(k, event)

        return g

    def set_camera_default(self, initial_camera, directrix) -> None:
        """Look at the directrix's bounding box from the front right, above."""
        X = np.asarray(directrix)
        c = 0.5 * (X.min(axis=0) + X.max(axis=0))
        r = float(np.linalg.norm(np.ptp(X, axis=0)))
        initial_camera.look_at = tuple(c)
        initial_camera.position = tuple(c + r * np.array([0.6, -0.6, 0.45]))
