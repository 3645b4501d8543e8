"""Shaded PNG renders of tubes: Pillow fills the triangles, numpy shades them and settles what is in front
(:mod:`ctubes.viz.zbuffer`).

Each strip gets its own colour, like the paper's figures. No OpenGL or display
is needed, so renders work in CI and on headless machines.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from ctubes.io.atomic import atomic_write_bytes
from ctubes.tolerances import TINY
from ctubes.viz.zbuffer import front_triangles

__all__ = ["PALETTE", "Projection", "projection", "rasterize", "render_tube", "tube_triangles", "view_rotation"]

#: Strip colours (sRGB 0-255), soft tones in the spirit of the paper's figures.
PALETTE = np.array([
    [90, 150, 205], [235, 150, 80], [110, 185, 120], [215, 100, 110], [160, 130, 200],
    [205, 185, 90], [90, 190, 190], [200, 130, 170], [150, 150, 150], [120, 110, 90],
], dtype=float)


def view_rotation(azimuth: float, elevation: float) -> np.ndarray:
    """Rotation whose rows are the camera's right, up and backward axes (z up world), angles in degrees."""
    az, el = np.radians(azimuth), np.radians(elevation)
    back = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross([0.0, 0.0, 1.0], back)
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0, 0])
    up = np.cross(back, right)
    return np.stack([right, up, back])


class Projection:
    """The orthographic camera of :func:`rasterize`: world points to pixel ``x``, ``y`` and depth (nearer larger)."""

    def __init__(self, rotation: np.ndarray, center: np.ndarray, scale: float, size):
        self.rotation, self.center, self.scale, self.size = rotation, center, float(scale), size

    def __call__(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cam = np.asarray(points, dtype=float) @ self.rotation.T
        W, H = self.size
        x = (cam[..., 0] - self.center[0]) * self.scale + W / 2
        return x, H / 2 - (cam[..., 1] - self.center[1]) * self.scale, cam[..., 2]


def projection(points, size, azimuth: float = 35.0, elevation: float = 25.0, margin: float = 0.06) -> Projection:
    """The camera that fits ``points (P, 3)`` into ``size`` pixels with ``margin`` (a fraction) left on each side."""
    W, H = size
    R = view_rotation(azimuth, elevation)
    cam = np.asarray(points, dtype=float).reshape(-1, 3) @ R.T
    lo, hi = cam[:, :2].min(axis=0), cam[:, :2].max(axis=0)
    extent = np.maximum(hi - lo, 1e-12)
    return Projection(R, 0.5 * (lo + hi), (1 - 2 * margin) * min(W / extent[0], H / extent[1]), (W, H))


def rasterize(points, triangles, face_colors, size=(800, 600), azimuth: float = 35.0, elevation: float = 25.0,
              background=(255, 255, 255), margin: float = 0.06, supersample: int = 2, lines=(),
              line_color=(40, 40, 48), depth_out: dict | None = None) -> Image.Image:
    """Render triangles with flat two-sided Lambert shading and a z-buffer.

    Parameters
    ----------
    points : (P, 3) float array
    triangles : (T, 3) int array
    face_colors : (T, 3) float array
        sRGB 0-255 per triangle.
    size : (width, height)
    azimuth, elevation : float
        Camera direction in degrees (orthographic camera, z up).

    depth_out : dict, optional
        Receives ``depth_at`` (flat pixel indices of the supersampled image to the depth of the surface there,
        larger nearer; -inf where nothing is drawn), ``size`` (that image's width and height, ``supersample``
        times ``size``) and ``projection`` (its :class:`Projection`), to test what is in sight.

    Returns
    -------
    PIL.Image.Image (RGB)
    """
    pts = np.asarray(points, dtype=float)
    tris = np.asarray(triangles, dtype=int)
    cols = np.asarray(face_colors, dtype=float)
    W, H = int(size[0]) * supersample, int(size[1]) * supersample
    project = projection(pts, (W, H), azimuth, elevation, margin)
    cam = pts @ project.rotation.T
    px, py, depth = project(pts)  # depth: larger is nearer the camera

    owner, depth_at = front_triangles(px[tris], py[tris], depth[tris], W, H)
    # the image is one lookup of packed RGBA words: a colour per triangle and the background at 0
    colours = np.empty((len(tris) + 1, 3))
    colours[0] = background
    colours[1:] = _shade(cam, tris, cols)
    image = _pack(colours)[owner + 1]
    _draw_lines(image, depth_at, (W, H), lines, project, depth, supersample, _pack(np.asarray([line_color]))[0])
    if depth_out is not None:
        depth_out.update(depth_at=depth_at, size=(W, H), projection=project)
    img = Image.frombuffer("RGBA", (W, H), image, "raw", "RGBA", 0, 1).convert("RGB")
    if supersample > 1:
        # the mean of each supersample x supersample block: looks as a Lanczos filter does here, ten times faster
        img = img.reduce(supersample)
    return img


def _pack(rgb) -> np.ndarray:
    """sRGB 0-255 colours ``(k, 3)`` as opaque little-endian RGBA words ``(k,)`` uint32, rounded."""
    c = np.round(np.asarray(rgb, dtype=float)).astype(np.uint32)
    return (c[:, 0] | (c[:, 1] << 8) | (c[:, 2] << 16) | np.uint32(255 << 24)).astype("<u4")  # bytes R, G, B, A


def _shade(cam, tris, cols) -> np.ndarray:
    """Flat two-sided Lambert shading of each triangle by a key and a fill light: ``(T, 3)`` sRGB."""
    a, b, c = cam[tris[:, 0]], cam[tris[:, 1]], cam[tris[:, 2]]
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), TINY)
    key = np.array([-0.35, 0.55, 0.75])
    key /= np.linalg.norm(key)
    fill = np.array([0.6, -0.2, 0.75])
    fill /= np.linalg.norm(fill)
    light = 0.38 + 0.5 * np.abs(n @ key) + 0.17 * np.abs(n @ fill)
    return np.clip(cols * light[:, None], 0, 255)



def _draw_lines(image, depth_at, size, lines, project, depth, supersample: int, line_color) -> None:
    """Draw polylines ``(k, 3)`` into ``image`` (row-major pixels of ``size``) where the surface (``depth_at`` flat
    pixel indices) does not hide them."""
    W, H = size
    R, center, s = project.rotation, project.center, project.scale
    span = float(np.ptp(depth)) if len(depth) else 1.0
    for line in lines:
        q = np.asarray(line, dtype=float) @ R.T
        lx = (q[:, 0] - center[0]) * s + W / 2
        ly = H / 2 - (q[:, 1] - center[1]) * s
        seg = np.hypot(np.diff(lx), np.diff(ly))
        steps = np.maximum(np.ceil(seg * 1.5).astype(int), 1)
        k = np.repeat(np.arange(len(seg)), steps)
        f = np.concatenate([np.arange(n) / n for n in steps])
        sx = lx[k] + f * (lx[k + 1] - lx[k])
        sy = ly[k] + f * (ly[k + 1] - ly[k])
        sz = q[k, 2] + f * (q[k + 1, 2] - q[k, 2])
        ix = np.clip(sx.astype(int), 0, W - 1)
        iy = np.clip(sy.astype(int), 0, H - 1)
        for dx in range(supersample):
            jx = np.clip(ix + dx - supersample // 2, 0, W - 1)
            pix = iy * W + jx
            image[pix[sz >= depth_at(pix) - 2e-3 * span]] = line_color


def tube_triangles(tube, color_offset: int = 0):
    """Triangles and per-triangle colours of a tube's strips (two per quad)."""
    faces, strip_of = tube.faces()
    tris = np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])
    colors = PALETTE[(np.concatenate([strip_of, strip_of]) + color_offset) % len(PALETTE)]
    return tube.vertices.reshape(-1, 3), tris, colors


def render_tube(tubes, path=None, size=(800, 600), azimuth: float = 35.0, elevation: float = 25.0,
                extra_meshes=(), gluing_curves: bool = True) -> Image.Image:
    """Render one tube or several, one colour per strip; write a PNG atomically if ``path`` is given.

    Parameters
    ----------
    tubes : Tube or sequence of Tube
    path : str or Path, optional
    size : (width, height) in pixels
    azimuth, elevation : float
        Camera direction in degrees.
    extra_meshes : sequence of (points (P, 3), triangles (T, 3)), optional
        Drawn in grey (connectors, supports).
    gluing_curves : bool
        Outline the strips along their gluing curves.

    Returns
    -------
    PIL.Image.Image
    """
    tubes = [tubes] if hasattr(tubes, "vertices") else list(tubes)
    all_pts, all_tris, all_cols, base, offset = [], [], [], 0, 0
    for tube in tubes:
        pts, tris, cols = tube_triangles(tube, offset)
        offset += tube.num_strips
        all_pts.append(pts)
        all_tris.append(tris + base)
        all_cols.append(cols)
        base += len(pts)
    for pts, tris in extra_meshes:
        pts, tris = np.asarray(pts, dtype=float), np.asarray(tris, dtype=int)
        all_pts.append(pts)
        all_tris.append(tris + base)
        all_cols.append(np.full((len(tris), 3), 175.0))
        base += len(pts)
    lines = [curve for tube in tubes for curve in tube.gluing_curves] if gluing_curves else []
    img = rasterize(np.concatenate(all_pts), np.concatenate(all_tris), np.concatenate(all_cols), size,
                    azimuth, elevation, lines=lines)
    if path is not None:
        buf = io.BytesIO()
        img.save(buf, format="PNG", compress_level=6)  # optimize=True: 5 times the time for 2 % less
        atomic_write_bytes(path, buf.getvalue())
    return img
