"""Independent checks of written cutting files: read the SVG / DXF back and measure (issue 12).

Nothing here calls the code that places tabs, slits, holes, folds or labels: the files are
parsed, every drawn element is assigned to the cut outline that contains it, and positions
are carried back to the 3D tube through the plan's placement (rotation + offset) and the
segment's flat rulings, which are congruent to the 3D quads.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
from matplotlib.path import Path as MplPath

SVG = "{http://www.w3.org/2000/svg}"
ORDER = {"engrave": 0, "score_mountain": 1, "score_valley": 1, "cut_inner": 2, "cut": 3}


def _points(d: str) -> np.ndarray:
    return np.array([float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", d)]).reshape(-1, 2)


def read_svg(path):
    """Elements of an SVG in document order: ``(layer, kind, sheet, data)`` with y up in sheet coordinates."""
    root = ET.parse(path).getroot()
    groups = {g.get("id"): g for g in root.findall(f"{SVG}g")}
    sheets = [(float(r.get("y")), float(r.get("height"))) for r in groups["sheet"].findall(f"{SVG}rect")]

    def where(y):
        for k, (top, h) in enumerate(sheets):
            if top - 1e-6 <= y <= top + h + 1e-6:
                return k, top + h
        raise AssertionError(f"y = {y} on no sheet")

    out = []
    for g in root.findall(f"{SVG}g"):
        layer = g.get("id")
        if layer == "sheet":
            continue
        for el in g:
            tag = el.tag.removeprefix(SVG)
            if tag == "path":
                P = _points(el.get("d"))
                k, base = where(P[0, 1])
                out.append((layer, "path", k, (np.c_[P[:, 0], base - P[:, 1]], el.get("d").strip().endswith("Z"))))
            elif tag == "circle":
                k, base = where(float(el.get("cy")))
                out.append((layer, "circle", k, (float(el.get("cx")), base - float(el.get("cy")), float(el.get("r")))))
            elif tag == "text":
                k, base = where(float(el.get("y")))
                a = -float(re.findall(r"-?[\d.]+", el.get("transform"))[0])
                out.append((layer, "text", k, (float(el.get("x")), base - float(el.get("y")), np.radians(a),
                                                float(el.get("textLength")), float(el.get("font-size")), el.text)))
    return out


def first_point(kind, data):
    if kind == "path":
        return data[0][0]
    return np.array(data[:2])


def assign_parts(elements):
    """Index of the closed ``cut`` outline (same sheet) holding each element's first point; -1 for none."""
    outlines = [(i, k, MplPath(d[0])) for i, (layer, kind, k, d) in enumerate(elements) if layer == "cut"]
    owner = []
    for i, (layer, kind, k, d) in enumerate(elements):
        if layer == "cut":
            owner.append(i)
            continue
        p = first_point(kind, d)
        hit = [j for j, kk, path in outlines if kk == k and path.contains_point(p, radius=1e-6)]
        hit = hit or [j for j, kk, path in outlines if kk == k and path.contains_point(p, radius=-1e-6)]
        owner.append(hit[0] if hit else -1)
    return owner


def layer_order_violations(elements, owner) -> int:
    """Parts with an element of an earlier operation (engrave < score < inner cuts < outline) after a later one."""
    seen: dict = {}
    bad = set()
    for (layer, *_), o in zip(elements, owner, strict=True):
        rank = ORDER[layer]
        if rank < seen.get(o, -1):
            bad.add(o)
        seen[o] = max(seen.get(o, -1), rank)
    return len(bad)


def match_segments(elements, segments):
    """For each ``cut`` element, the segment whose placed outline it is (max vertex distance under 1e-3)."""
    from ctubes.fabrication.drawing import transform

    out = {}
    for i, (layer, _kind, k, data) in enumerate(elements):
        if layer != "cut":
            continue
        P = data[0]
        for seg in segments:
            if seg.sheet != k or len(seg.outline) != len(P):
                continue
            Q = transform(seg.outline, seg.angle, seg.offset)
            if np.abs(Q - P).max() < 1e-3:
                out[i] = seg
                break
    return out


def to_flat(seg, P):
    """Sheet points back into the segment's flat frame."""
    c, s = np.cos(seg.angle), np.sin(seg.angle)
    d = np.asarray(P, dtype=float) - np.asarray(seg.offset)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def foot(seg, p):
    """Nearest point of a part's glued sides to flat point ``p``: ``(distance, side, quad k, fraction)``."""
    best = None
    for side in (0, 1):
        a, b = seg.rulings[:-1, side], seg.rulings[1:, side]
        ab = b - a
        t = np.clip(np.einsum("kd,kd->k", p - a, ab) / np.maximum(np.einsum("kd,kd->k", ab, ab), 1e-300), 0, 1)
        d = np.linalg.norm(p - (a + t[:, None] * ab), axis=1)
        k = int(np.argmin(d))
        if best is None or d[k] < best[0]:
            best = (float(d[k]), side, k, float(t[k]))
    return best


def to_3d(tubes, seg, side, k, f, scale):
    S3 = tubes[seg.tube].strips()
    s, j = seg.quad_strip[k], seg.quad_j[k]
    return scale * ((1 - f) * S3[s, j, side] + f * S3[s, j + 1, side])


def curve_of(tubes, seg, side, k):
    """``(tube, gluing curve)`` of side ``side`` of quad ``k`` (a polygon tube's side s, s + 1; a graph's edge)."""
    from ctubes.fabrication.topology import side_curves

    return seg.tube, int(side_curves(tubes[seg.tube])[seg.quad_strip[k], side])


def end_distance(seg, p) -> float:
    R = seg.rulings
    out = []
    for r in (0, -1):
        a, b = R[r, 0], R[r, 1]
        t = np.clip(np.dot(p - a, b - a) / max(np.dot(b - a, b - a), 1e-300), 0, 1)
        out.append(float(np.linalg.norm(p - (a + t * (b - a)))))
    return min(out)


def joints(elements, segments, tubes, scale, tab_width):
    """Side tabs (necks), slits and holes of every part, carried to 3D.

    Returns
    -------
    tabs : list of (neck heights (2,), 3D feet (2, 3), seg, (tube, gluing curve))
    slits : list of (insets (2,), 3D feet (2, 3), seg)
    holes : list of (3D foot (3,), (tube, strip), seg)
    """
    parts = match_segments(elements, segments)
    owner = assign_parts(elements)
    tabs, slits, holes = [], [], []
    for i, seg in parts.items():
        if seg.kind != "strip":
            continue
        P = to_flat(seg, elements[i][3][0])
        body = MplPath(np.concatenate([seg.rulings[:, 1], seg.rulings[::-1, 0]]))
        out = ~body.contains_points(P, radius=1e-9) & ~body.contains_points(P, radius=-1e-9)
        far = np.array([foot(seg, p)[0] for p in P]) > 0.05 * tab_width
        out &= far
        if out.all():
            continue
        start = int(np.flatnonzero(~out)[0])
        order = np.roll(np.arange(len(P)), -start)
        run = []
        for idx in list(order) + [order[0]]:
            if out[idx]:
                run.append(idx)
            elif run:
                a, b = P[run[0]], P[run[-1]]
                fa, fb = foot(seg, a), foot(seg, b)
                if fa[0] < end_distance(seg, a) and fb[0] < end_distance(seg, b):  # a side tab, not an end tab
                    tabs.append((np.array([fa[0], fb[0]]), np.array([to_3d(tubes, seg, *fa[1:], scale),
                                                                     to_3d(tubes, seg, *fb[1:], scale)]), seg,
                                 curve_of(tubes, seg, fa[1], fa[2])))
                run = []
    for e, (layer, kind, _k, d) in enumerate(elements):
        if layer != "cut_inner" or owner[e] not in parts:
            continue
        seg = parts[owner[e]]
        if kind == "path":
            P = to_flat(seg, d[0])
            if d[1]:  # a slit with a width: its centre line
                P = np.array([0.5 * (P[0] + P[3]), 0.5 * (P[1] + P[2])])
            ends = [foot(seg, p) for p in P[[0, -1]]]
            slits.append((np.array([f[0] for f in ends]), np.array([to_3d(tubes, seg, *f[1:], scale) for f in ends]),
                          seg))
        else:
            f = foot(seg, to_flat(seg, np.array(d[:2])))
            holes.append((to_3d(tubes, seg, *f[1:], scale), (seg.tube, int(seg.quad_strip[f[2]])), seg))
    return tabs, slits, holes


def pair_tabs_and_slits(tabs, slits, tol=0.2):
    """Unpaired tabs, unpaired slits and, for the pairs, the worst |neck height - slit inset|."""
    used = np.zeros(len(slits), bool)
    unpaired_tabs, worst = 0, 0.0
    ends = np.array([s[1] for s in slits]).reshape(-1, 2, 3)
    for heights, feet, *_ in tabs:
        d = np.linalg.norm(ends - feet[None], axis=2).max(axis=1)
        d_rev = np.linalg.norm(ends[:, ::-1] - feet[None], axis=2).max(axis=1)
        dd = np.minimum(d, d_rev)
        k = int(np.argmin(dd)) if len(dd) else -1
        if k < 0 or dd[k] > tol:
            unpaired_tabs += 1
            continue
        used[k] = True
        inset = slits[k][0] if d[k] <= d_rev[k] else slits[k][0][::-1]
        worst = max(worst, float(np.abs(heights - inset).max()))
    return unpaired_tabs, int((~used).sum()), worst


def unpaired_holes(holes, degree_of, tol=0.2) -> int:
    """Holes that do not have a partner on every other strip of their gluing curve within ``tol``."""
    if not holes:
        return 0
    X = np.array([h[0] for h in holes])
    owners = [h[1] for h in holes]
    bad = 0
    for _i, (x, _who, seg) in enumerate(holes):
        near = np.flatnonzero(np.linalg.norm(X - x, axis=1) < tol)
        strips = {owners[j] for j in near}
        if len(strips) < degree_of(seg, x):
            bad += 1
    return bad


def text_boxes(elements):
    """``(sheet, corners (4, 2))`` of every text as rendered (``textLength`` by font size)."""
    out = []
    for _layer, kind, k, d in elements:
        if kind != "text":
            continue
        x, y, a, w, h, _ = d
        u, v = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        c = np.array([x, y])
        out.append((k, np.array([c - w / 2 * u - h / 2 * v, c + w / 2 * u - h / 2 * v, c + w / 2 * u + h / 2 * v,
                                 c - w / 2 * u + h / 2 * v])))
    return out


def overlapping_pairs(boxes, tol=1e-6) -> int:
    """Pairs of boxes on the same sheet that overlap by more than ``tol`` (separating axes)."""
    count = 0
    for i in range(len(boxes)):
        ki, A = boxes[i]
        for j in range(i + 1, len(boxes)):
            kj, B = boxes[j]
            if ki != kj or (A.max(0) < B.min(0)).any() or (B.max(0) < A.min(0)).any():
                continue
            apart = False
            for R in (A, B):
                for e in (R[1] - R[0], R[3] - R[0]):
                    e = e / np.linalg.norm(e)
                    pa, pb = A @ e, B @ e
                    if pa.max() <= pb.min() + tol or pb.max() <= pa.min() + tol:
                        apart = True
            count += not apart
    return count
