"""Which strips share each gluing curve: a polygon tube's ring or a line network's graph (Fig. 20).

Side 0 of strip ``s`` lies on gluing curve ``side_curves[s, 0]``, side 1 on
``side_curves[s, 1]``. For a :class:`ctubes.Tube` these are ``s`` and ``s + 1``
(mod N when the generatrix is closed); for a :class:`ctubes.variants.line_network.NetworkTube`
they are the graph edge's two vertices, and a curve may carry any number of strips.

Joining rule: glue tabs (and zipper tabs) only where exactly two strips meet, so
that a tab always has one plain partner edge to land on. Where three or more strips
share a curve, stacking tabs would not close the junction, so those edges get
stitching holes instead (the same holes, at the same arc lengths, on every strip of
that curve, to be tied or riveted through all layers); with ``joining = "none"``
they stay plain.
"""

from __future__ import annotations

import numpy as np

__all__ = ["curve_degrees", "is_line_network", "other_strips", "side_curves", "tab_first"]


def is_line_network(tube) -> bool:
    """True for a tube with a graph generatrix (has ``edges``)."""
    return hasattr(tube, "edges")


def side_curves(tube) -> np.ndarray:
    """Gluing curve on each side of each strip: ``(S, 2)`` int array.

    Examples
    --------
    >>> import ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("circle", 8), 9, closed=True)
    >>> side_curves(ctubes.build_tube(X, ctubes.regular_polygon(3, 0.2))).tolist()
    [[0, 1], [1, 2], [2, 0]]
    """
    if is_line_network(tube):
        return np.asarray(tube.edges, dtype=np.int64).reshape(-1, 2)
    s = np.arange(tube.num_strips)
    return np.stack([s, (s + 1) % tube.N], axis=1)


def curve_degrees(sides, num_curves: int) -> np.ndarray:
    """Strips on each gluing curve: ``(N,)`` int array."""
    return np.bincount(np.asarray(sides).ravel(), minlength=num_curves)


def other_strips(sides, num_curves: int) -> np.ndarray:
    """The other strips on each side's gluing curve: ``(S, 2, D)`` int array, ascending, ``-1`` padded.

    ``D`` is the largest curve degree minus one (at least 1).

    Examples
    --------
    Three strips on curve 1 (side 1 of strip 0, side 0 of strips 1 and 2):

    >>> other_strips([[0, 1], [1, 2], [1, 3]], 4)[[0, 1, 2], [1, 0, 0]].tolist()
    [[1, 2], [0, 2], [0, 1]]
    """
    sc = np.asarray(sides, dtype=np.int64)
    D = max(int(curve_degrees(sc, num_curves).max()) - 1, 1)
    out = np.full((len(sc), 2, D), -1, dtype=np.int64)
    for s in range(len(sc)):
        for side in (0, 1):
            g = sc[s, side]
            on = sorted({int(t) for t in np.flatnonzero((sc == g).any(axis=1))} - {s})
            out[s, side, :len(on)] = on
    return out


def tab_first(sides, num_curves: int) -> np.ndarray:
    """Which of the two strips on a degree-2 curve is the curve's "first" part: ``(S, 2)`` bool.

    The first part carries the even tab groups (``alternate``) or every tab
    (``one_sided``), its partner the odd ones. Between two different sides the
    side-1 (B) part is first, which for a polygon tube is the usual "strip
    ``g - 1``'s side B"; between two equal sides the lower strip index is first.
    """
    sc = np.asarray(sides, dtype=np.int64)
    first = np.zeros(sc.shape, dtype=bool)
    for g in range(num_curves):
        on = np.argwhere(sc == g)  # rows (strip, side), strips ascending
        if len(on) != 2:
            continue
        (s0, d0), (s1, d1) = on.tolist()
        if d0 != d1:
            first[(s0, d0) if d0 == 1 else (s1, d1)] = True
        else:
            first[s0, d0] = True
    return first
