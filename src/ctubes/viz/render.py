"""Shaded PNG renders of tubes: a small z-buffer rasterizer in numpy.

Each strip gets its own colour, like the paper's figures. No OpenGL or display
is needed, so renders work in CI and on headless machines.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from ctubes.io.atomic import atomic_write_bytes
from ctubes.tolerances import TINY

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
        Receives ``zbuf`` (the depth buffer, ``supersample`` times the size, larger nearer; -inf where
        nothing is drawn) and ``projection`` (its :class:`Projection`), to test what is in sight.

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

    shaded = _shade(cam, tris, cols)

    zbuf = np.full((H, W), -np.inf)
    image = np.empty((H, W, 3))
    image[:] = background
    X, Y, Z = px[tris], py[tris], depth[tris]
    x0 = np.clip(np.floor(X.min(axis=1)).astype(int), 0, W - 1)
    x1 = np.clip(np.ceil(X.max(axis=1)).astype(int), 0, W - 1)
    y0 = np.clip(np.floor(Y.min(axis=1)).astype(int), 0, H - 1)
    y1 = np.clip(np.ceil(Y.max(axis=1)).astype(int), 0, H - 1)
    area = (X[:, 1] - X[:, 0]) * (Y[:, 2] - Y[:, 0]) - (X[:, 2] - X[:, 0]) * (Y[:, 1] - Y[:, 0])
    for t in np.flatnonzero(np.abs(area) > 1e-12):
        gx, gy = np.meshgrid(np.arange(x0[t], x1[t] + 1) + 0.5, np.arange(y0[t], y1[t] + 1) + 0.5)
        w0 = ((X[t, 1] - gx) * (Y[t, 2] - gy) - (X[t, 2] - gx) * (Y[t, 1] - gy)) / area[t]
        w1 = ((X[t, 2] - gx) * (Y[t, 0] - gy) - (X[t, 0] - gx) * (Y[t, 2] - gy)) / area[t]
        w2 = 1.0 - w0 - w1
        inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
        if not inside.any():
            continue
        z = w0 * Z[t, 0] + w1 * Z[t, 1] + w2 * Z[t, 2]
        sub = zbuf[y0[t]:y1[t] + 1, x0[t]:x1[t] + 1]
        win = inside & (z > sub)
        sub[win] = z[win]
        image[y0[t]:y1[t] + 1, x0[t]:x1[t] + 1][win] = shaded[t]
    _draw_lines(image, zbuf, lines, project, depth, supersample, line_color)
    if depth_out is not None:
        depth_out.update(zbuf=zbuf, projection=project)
    img = Image.fromarray(np.round(image).astype(np.uint8), "RGB")
    if supersample > 1:
        img = img.resize((int(size[0]), int(size[1])), Image.Resampling.LANCZOS)
    return img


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



def _draw_lines(image, zbuf, lines, project, depth, supersample: int, line_color) -> None:
    """Draw polylines ``(k, 3)`` into ``image`` where they are not hidden by the z-buffer."""
    H, W = zbuf.shape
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
            visible = sz >= zbuf[iy, jx] - 2e-3 * span
            image[iy[visible], jx[visible]] = line_color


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
        img.save(buf, format="PNG", optimize=True)
        atomic_write_bytes(path, buf.getvalue())
    return img
