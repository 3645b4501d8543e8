"""Joints where a strip was cut into segments: end tabs, splice plates and end-neighbour labels.

A strip too long for the sheet is cut at rulings; each cut is a butt joint, the weakest
place of the tube, so it gets a joint too (``fabrication.end_joint``):

* ``tab``: a glue tab on the first segment's end ruling, glued behind the next segment
  (the flap of Pepakura and Blender's Export Paper Model);
* ``splice``: a splice plate, its own part: the strip itself from ``splice_length`` before
  the cut to ``splice_length`` after it, unrolled in one piece and glued behind both
  segments, so it bends with them;
* ``none``: the plain butt joint.

Either way both segments name each other next to the cut (``-> A2`` at A1's end, ``A1 ->`` at A2's start).
"""

from __future__ import annotations

import numpy as np

from ctubes.core.unroll import unroll_quads
from ctubes.fabrication.segments import Segment, fit_angle
from ctubes.fabrication.sides import orient_flat, quad_centres
from ctubes.fabrication.tabs import tab_path_is_clear, tab_polygon

__all__ = ["end_tab", "label_ends", "link_ends", "splice_plates"]


def link_ends(segments, flat_chains) -> None:
    """Set every strip segment's ``prev`` and ``next`` along its chain (a loop's last one is followed by its first)."""
    by_chain: dict[int, list[int]] = {}
    for k, seg in enumerate(segments):
        if seg.kind == "strip":
            by_chain.setdefault(seg.chain, []).append(k)
    for c, ks in by_chain.items():
        ks.sort(key=lambda k: segments[k].q0)
        for a, b in zip(ks[:-1], ks[1:], strict=True):
            segments[a].next, segments[b].prev = b, a
        if flat_chains[c].chain.loop:
            segments[ks[-1]].next, segments[ks[0]].prev = ks[0], ks[-1]


def _reach(seg: Segment, length: float, from_end: bool) -> int:
    """Quads of ``seg`` covering ``length`` along its mid-line from its end (or start), at least one."""
    m = seg.rulings.mean(axis=1)
    step = np.linalg.norm(np.diff(m, axis=0), axis=1)
    s = np.cumsum(step[::-1] if from_end else step)
    return int(min(np.searchsorted(s, length) + 1, seg.num_quads))


def splice_plates(segments, flat_chains, tubes, scale: float, length: float, side: str, box, rotation: str) -> list:
    """A splice plate across every cut between two segments of a strip (call :func:`link_ends` first).

    ``box`` is the ``(width, height)`` a part must fit (for its ``fit_angle``). Each plate is a
    Segment of kind ``splice`` named after the two parts it joins (``A1+A2``).
    """
    plates = []
    for seg in list(segments):
        if seg.kind != "strip" or seg.next < 0:
            continue
        nxt = segments[seg.next]
        fc = flat_chains[seg.chain]
        a, b = _reach(seg, length, True), _reach(nxt, length, False)
        idx = np.concatenate([np.arange(seg.q1 - a, seg.q1), np.arange(nxt.q0, nxt.q0 + b)])
        near, far = fc.near[idx], fc.far[idx]
        fn, ff = unroll_quads(near, far)
        centre = quad_centres(tubes[fc.tube].directrix, fc.quad_j[idx])
        fn, ff = orient_flat(near, far, fn, ff, centre, side)
        R = scale * np.concatenate([fn[:1], ff], axis=0)
        plate = Segment(id=f"{seg.id}+{nxt.id}", chain=seg.chain, kind="splice", q0=0, q1=len(idx),
                        quad_strip=fc.quad_strip[idx], quad_j=fc.quad_j[idx], rulings=R, tube=seg.tube)
        plate.fit_angle = fit_angle(R.reshape(-1, 2), *box, rotation, plate.chord_angle())
        plates.append(plate)
    return plates


def end_tab(seg: Segment, width: float, angle_deg: float, others) -> np.ndarray | None:
    """Outer corners ``(2, 2)`` of a glue tab on ``seg``'s end ruling (next to side 1, then side 0), or None.

    The tab is shrunk (halved up to twice) until it keeps clear of the part and of its other tabs ``others``.
    """
    R = seg.rulings
    base = np.array([R[-1, 1], R[-1, 0]])
    into = R[-2].mean(axis=0) - R[-1].mean(axis=0)
    body = seg.body
    w = width
    for _ in range(3):
        corners = tab_polygon(base, into, w, angle_deg)
        if corners is not None and tab_path_is_clear(base, np.array(corners), body, others):
            return np.array(corners)
        w *= 0.5
    return None


def label_ends(placer, seg: Segment, segments, heading) -> None:
    """Name the segment before and after ``seg`` next to its start and end ruling: ``A7 ->`` at A1's start (A7
    comes before it), ``-> A2`` at its end (A2 follows)."""
    R, n = seg.rulings, seg.num_quads
    ends = ((seg.prev, 0, [1, 2, 3, 4, 6], "{} ->"), (seg.next, n, [-1, -2, -3, -4, -6], "-> {}"))
    for other, r0, tries, text in ends:
        if other < 0:
            continue
        placer.place(text.format(segments[other].id), r0, lambda r, h: 0.5 * (R[r, 0] + R[r, 1]),
                     lambda r: heading[r], "end", tries=[t for t in tries if 0 <= r0 + t <= n])
