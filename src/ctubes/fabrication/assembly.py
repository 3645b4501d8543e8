"""The assembly map: the 3D tube with every cut part in its own colour and labelled with its id.

The parts on the sheets carry their id and their neighbours' ids; this picture answers the other
question a maker has, where on the tube each part goes. Every quad of the tube is coloured by the
part it was cut into, and each part's id is written on it: at the quad nearest the part's middle that
is in sight and leaves room for the label (parts hidden in this view get none).
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ctubes.io.atomic import atomic_write_bytes
from ctubes.viz.render import PALETTE, rasterize

__all__ = ["assembly_image", "quad_parts", "write_assembly_png"]


def quad_parts(tube, segments, tube_index: int = 0) -> np.ndarray:
    """The part (index into ``segments``) each quad of ``tube`` was cut into: ``(S, M - 1)`` int, -1 where none.

    Parameters
    ----------
    tube : ctubes.Tube or ctubes.variants.line_network.NetworkTube
    segments : list of ctubes.fabrication.segments.Segment
        Parts of every tube (``seg.tube`` says whose); support patches are left out.
    tube_index : int
    """
    owner = np.full((tube.num_strips, tube.M - 1), -1, dtype=int)
    for k, seg in enumerate(segments):
        if seg.tube != tube_index or seg.kind != "strip":
            continue
        owner[np.asarray(seg.quad_strip, dtype=int), np.asarray(seg.quad_j, dtype=int)] = k
    return owner


def assembly_image(tubes, segments, size=(1000, 760), azimuth: float = 35.0, elevation: float = 25.0,
                   font_size: int = 15) -> Image.Image:
    """Render the tubes with one colour per cut part and each part's id on it.

    Parameters
    ----------
    tubes : list of ctubes.Tube or NetworkTube
    segments : list of Segment
        What :func:`ctubes.fabrication.layout.plan` cut.
    size : (width, height) pixels

    Returns
    -------
    PIL.Image.Image
    """
    points, triangles, colours, base = [], [], [], 0
    centre_of = {}  # part -> (n, 3) centroids of its quads, in the order they were cut (along the strip)
    for t, tube in enumerate(tubes):
        faces, strip_of = tube.faces()
        N = tube.vertices.shape[1]
        j = faces[:, 0] // N  # faces are quads (j, i0), (j, i1), (j + 1, i1), (j + 1, i0)
        owner = quad_parts(tube, segments, t)[strip_of, j]
        rgb = np.where(owner[:, None] >= 0, PALETTE[np.maximum(owner, 0) % len(PALETTE)], 200.0)
        V = tube.vertices.reshape(-1, 3)
        points.append(V)
        triangles.append(np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]]) + base)
        colours.append(np.concatenate([rgb, rgb]))
        base += len(V)
        quad_of = {(int(s), int(jj)): q for q, (s, jj) in enumerate(zip(strip_of, j, strict=True))}
        centroids = V[faces].mean(axis=1)
        for k, seg in enumerate(segments):
            if seg.tube == t and seg.kind == "strip":
                centre_of[k] = centroids[[quad_of[(int(s), int(jj))] for s, jj in
                                          zip(seg.quad_strip, seg.quad_j, strict=True)]]
    P = np.concatenate(points)
    seen: dict = {}
    image = rasterize(P, np.concatenate(triangles), np.concatenate(colours), size, azimuth, elevation,
                      depth_out=seen)
    zbuf, project = seen["zbuf"], seen["projection"]
    ss = zbuf.shape[1] / size[0]
    span = float(np.ptp(project(P)[2])) or 1.0
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default(size=font_size)
    placed: list[tuple[float, float, float, float]] = []
    for k, centres in sorted(centre_of.items()):
        text = segments[k].id
        box = draw.textbbox((0, 0), text, font=font)
        w, h = box[2] - box[0] + 6, box[3] - box[1] + 6
        x, y, depth = project(centres)
        ix = np.clip(x.astype(int), 0, zbuf.shape[1] - 1)
        iy = np.clip(y.astype(int), 0, zbuf.shape[0] - 1)
        visible = depth >= zbuf[iy, ix] - 2e-3 * span
        # From the middle of the part outwards: the first quad in sight whose label overlaps no other label.
        order = np.argsort(np.abs(np.arange(len(centres)) - (len(centres) - 1) / 2), kind="stable")
        spot = None
        for q in order:
            if not visible[q]:
                continue
            left, top = x[q] / ss - w / 2, y[q] / ss - h / 2
            rect = (left, top, left + w, top + h)
            if all(rect[2] < r[0] or rect[0] > r[2] or rect[3] < r[1] or rect[1] > r[3] for r in placed):
                spot = rect
                break
        if spot is None:
            continue  # hidden behind other parts in this view, or no room
        placed.append(spot)
        draw.rounded_rectangle(spot, radius=3, fill=(255, 255, 255),
                               outline=tuple(int(c) for c in PALETTE[k % len(PALETTE)]), width=2)
        draw.text((spot[0] + 3 - box[0], spot[1] + 3 - box[1]), text, fill=(20, 20, 20), font=font)
    return image


def write_assembly_png(path, tubes, segments, size=(1000, 760)) -> None:
    """Write :func:`assembly_image` as a PNG, atomically."""
    buf = io.BytesIO()
    assembly_image(tubes, segments, size).save(buf, format="PNG", optimize=True)
    atomic_write_bytes(path, buf.getvalue())
