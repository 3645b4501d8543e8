"""The assembly map: the 3D tube with every cut part in its own colour and labelled with its id.

The parts on the sheets carry their id and their neighbours' ids; this picture answers the other
question a maker has, where on the tube each part goes. Every quad of the tube is coloured by the
part it was cut into, and each part's id is written on it: at the quad nearest the part's middle that
is in sight and leaves room for the label. One view hides the back of the tube, so the picture has
several (:data:`VIEWS`, around and from above and below): each view labels the parts no earlier view
could, and a last, exploded view (every part moved away from the tube's centre) labels all it can.
A network's connectors are drawn in grey.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ctubes.io.atomic import atomic_write_bytes
from ctubes.viz.render import PALETTE, rasterize

__all__ = ["assembly_image", "quad_parts", "VIEWS", "write_assembly_png"]

#: (azimuth, elevation) in degrees of the views of the assembly map, before the exploded one.
VIEWS = ((35.0, 25.0), (155.0, 25.0), (275.0, 25.0), (35.0, 80.0), (215.0, -40.0))
#: How far each part moves out in the exploded view, relative to its distance from the centre.
EXPLODE = 0.35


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


def _scene(tubes, segments, explode: float = 0.0, connectors=()):
    """Points, triangles, colours of the tubes (parts moved out by ``explode``) and each part's quad centres."""
    points, triangles, colours, base = [], [], [], 0
    centre_of = {}  # part -> (n, 3) centroids of its quads, in the order they were cut (along the strip)
    middle = np.concatenate([t.vertices.reshape(-1, 3) for t in tubes]).mean(axis=0)
    for t, tube in enumerate(tubes):
        faces, strip_of = tube.faces()
        N = tube.vertices.shape[1]
        j = faces[:, 0] // N  # faces are quads (j, i0), (j, i1), (j + 1, i1), (j + 1, i0)
        owner = quad_parts(tube, segments, t)[strip_of, j]
        rgb = np.where(owner[:, None] >= 0, PALETTE[np.maximum(owner, 0) % len(PALETTE)], 200.0)
        V = tube.vertices.reshape(-1, 3)
        centroids = V[faces].mean(axis=1)
        quad_of = {(int(s), int(jj)): q for q, (s, jj) in enumerate(zip(strip_of, j, strict=True))}
        F = faces
        if explode > 0:
            # every face gets its own corners, moved with its part
            shift = np.zeros((len(faces), 3))
            for k in np.unique(owner[owner >= 0]):
                sel = owner == k
                shift[sel] = explode * (centroids[sel].mean(axis=0) - middle)
            V = (V[faces] + shift[:, None, :]).reshape(-1, 3)
            centroids = centroids + shift
            F = np.arange(4 * len(faces)).reshape(-1, 4)
        points.append(V)
        triangles.append(np.concatenate([F[:, [0, 1, 2]], F[:, [0, 2, 3]]]) + base)
        colours.append(np.concatenate([rgb, rgb]))
        base += len(V)
        for k, seg in enumerate(segments):
            if seg.tube == t and seg.kind == "strip":
                centre_of[k] = centroids[[quad_of[(int(s), int(jj))] for s, jj in
                                          zip(seg.quad_strip, seg.quad_j, strict=True)]]
    for V, F in connectors:
        F = np.asarray(F, dtype=int)
        tri = F if F.shape[1] == 3 else np.concatenate([F[:, [0, 1, 2]], F[:, [0, 2, 3]]])
        points.append(np.asarray(V, dtype=float))
        triangles.append(tri + base)
        colours.append(np.full((len(tri), 3), 150.0))
        base += len(V)
    return np.concatenate(points), np.concatenate(triangles), np.concatenate(colours), centre_of


def _label_view(image, seen: dict, P, centre_of: dict, segments, skip: set, font, size) -> set:
    """Write the ids of the parts in ``centre_of`` but not in ``skip`` that are in sight; returns those labelled."""
    depth_at, (W, H), project = seen["depth_at"], seen["size"], seen["projection"]
    ss = W / size[0]
    span = float(np.ptp(project(P)[2])) or 1.0
    draw = ImageDraw.Draw(image)
    placed: list[tuple[float, float, float, float]] = []
    done = set()
    for k, centres in sorted(centre_of.items()):
        if k in skip:
            continue
        text = segments[k].id
        box = draw.textbbox((0, 0), text, font=font)
        w, h = box[2] - box[0] + 6, box[3] - box[1] + 6
        x, y, depth = project(centres)
        ix = np.clip(x.astype(int), 0, W - 1)
        iy = np.clip(y.astype(int), 0, H - 1)
        visible = depth >= depth_at(iy * W + ix) - 2e-3 * span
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
        done.add(k)
        draw.rounded_rectangle(spot, radius=3, fill=(255, 255, 255),
                               outline=tuple(int(c) for c in PALETTE[k % len(PALETTE)]), width=2)
        draw.text((spot[0] + 3 - box[0], spot[1] + 3 - box[1]), text, fill=(20, 20, 20), font=font)
    return done


def assembly_image(tubes, segments, size=(1500, 1000), font_size: int = 15, connectors=(),
                   views=VIEWS, labelled: set | None = None) -> Image.Image:
    """Render the tubes from several sides and exploded, one colour per cut part and each part's id on it.

    Parameters
    ----------
    tubes : list of ctubes.Tube or NetworkTube
    segments : list of Segment
        What :func:`ctubes.fabrication.layout.plan` cut.
    size : (width, height) pixels
        Of the whole picture: a grid of ``len(views) + 1`` panels, three per row.
    connectors : list of (V (n, 3), F (f, 3 or 4)) meshes
        A network's connectors, drawn grey.
    views : sequence of (azimuth, elevation)
    labelled : set, optional
        Receives the indices of the parts labelled in some view other than the exploded one.

    Returns
    -------
    PIL.Image.Image
    """
    panels = [(az, el, 0.0) for az, el in views] + [(views[0][0], views[0][1], EXPLODE)]
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    pw, ph = int(size[0]) // cols, int(size[1]) // rows
    out = Image.new("RGB", (int(size[0]), int(size[1])), (255, 255, 255))
    font = ImageFont.load_default(size=font_size)
    done: set = set()
    scenes = {}
    for n, (az, el, explode) in enumerate(panels):
        if explode not in scenes:
            scenes[explode] = _scene(tubes, segments, explode, connectors)
        P, T, C, centre_of = scenes[explode]
        seen: dict = {}
        image = rasterize(P, T, C, (pw, ph), az, el, depth_out=seen)
        skip = done if explode == 0 else set()
        got = _label_view(image, seen, P, centre_of, segments, skip, font, (pw, ph))
        if explode == 0:
            done |= got
        ImageDraw.Draw(image).text((6, 4), "exploded" if explode else f"view {n + 1}: azimuth {az:g}, "
                                   f"elevation {el:g}", fill=(90, 90, 90), font=font)
        out.paste(image, ((n % cols) * pw, (n // cols) * ph))
    if labelled is not None:
        labelled |= done
    return out


def write_assembly_png(path, tubes, segments, size=(1500, 1000), connectors=()) -> None:
    """Write :func:`assembly_image` as a PNG, atomically."""
    buf = io.BytesIO()
    # zlib level 6: a fifth of the time of optimize=True (level 9), the file 2 % larger
    assembly_image(tubes, segments, size, connectors=connectors).save(buf, format="PNG", compress_level=6)
    atomic_write_bytes(path, buf.getvalue())
