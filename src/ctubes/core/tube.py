"""A small dataclass that keeps a constructed tube together with its inputs."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ctubes._display import html
from ctubes.core.construction import construct
from ctubes.core.faces import edge_faces, edge_strips, strip_edges
from ctubes.core.generatrix import place_generatrix, signed_area
from ctubes.core.metrics import closure_report, max_quad_nonplanarity, signed_gluing_edge_lengths
from ctubes.core.mtube import bisector_normals, defect_angle, is_closed

__all__ = ["build_tube", "SweptShape", "Tube"]


class SweptShape:
    """Shape accessors shared by every swept tube: anything with ``vertices (M, N, 3)``.

    The strips come from :attr:`generatrix_edges` (consecutive vertices of a polygon, or a line
    network's graph edges), so faces and strips are built once, by :mod:`ctubes.core.faces`.
    """

    @property
    def M(self) -> int:
        return self.vertices.shape[0]

    @property
    def N(self) -> int:
        return self.vertices.shape[1]

    @property
    def gluing_curves(self) -> np.ndarray:
        """(N, M, 3) float array: gluing curve ``i`` is ``gluing_curves[i]``."""
        return self.vertices.transpose(1, 0, 2)

    @property
    def generatrix_edges(self) -> np.ndarray:
        """(E, 2) int array: strip ``e`` lies between gluing curves ``generatrix_edges[e]``.

        Consecutive vertices ``(i, i + 1)`` of a polygon generatrix (mod N when it is closed).
        """
        return strip_edges(self.N, self.closed_generatrix)

    @property
    def num_strips(self) -> int:
        return len(self.generatrix_edges)

    def strips(self) -> np.ndarray:
        """(S, M, 2, 3) float array of ruling pairs, see :func:`ctubes.core.faces.edge_strips`."""
        return edge_strips(self.vertices, self.generatrix_edges)

    def faces(self) -> tuple[np.ndarray, np.ndarray]:
        """Quad faces and their strip ids, see :func:`ctubes.core.faces.edge_faces`."""
        return edge_faces(self.M, self.N, self.generatrix_edges)

    def _repr_html_(self) -> str | None:
        """Jupyter shows the tube in 3D (the snapshot of :mod:`ctubes.viz.snapshot`, see :mod:`ctubes._display`)."""
        return html(self)


@dataclass(frozen=True)
class Tube(SweptShape):
    """A discrete C-tube: the construction's inputs and its gluing curves.

    Attributes
    ----------
    directrix : (M, 3) float array
    vertices : (M, N, 3) float array
        Gluing curves, ``vertices[j, i] = G_i(t_j)``.
    plane_normals : (M, 3) or (M, N, 3) float array
    apex : (M,) float array
    closed_generatrix : bool
        N strips if True, N - 1 if False.
    """

    directrix: np.ndarray
    vertices: np.ndarray
    plane_normals: np.ndarray
    apex: np.ndarray
    closed_generatrix: bool = True
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def closed_directrix(self) -> bool:
        return is_closed(self.directrix)

    def metrics(self) -> dict:
        """Planarity, gluing-edge lengths and, for a closed directrix, closure and defect angle."""
        lengths = np.asarray(signed_gluing_edge_lengths(self.vertices, self.directrix))
        out = {
            "M": self.M,
            "N": self.N,
            "strips": self.num_strips,
            "max_quad_nonplanarity": max_quad_nonplanarity(self.vertices, self.closed_generatrix),
            "min_gluing_edge_length": float(lengths.min()),
        }
        if self.closed_directrix:
            out.update(closure_report(self.vertices))
            out["defect_angle_deg"] = float(np.degrees(defect_angle(self.directrix)))
        return out


def build_tube(directrix, profile, plane_normals=None, apex=None, theta: float = 0.0, scale: float = 1.0,
               closed_generatrix: bool | None = None, up=None) -> Tube:
    """Place ``profile`` at the start of ``directrix`` and construct the tube.

    Parameters
    ----------
    directrix : (M, 3) float array
    profile : (N, 2) or (N, 3) float array
        See :func:`ctubes.place_generatrix`.
    plane_normals : (M, 3) or (M, N, 3) float array, optional
        Defaults to the bisecting planes (an M-tube).
    apex : (M,) float array, optional
        Defaults to ones.
    theta, scale : float
        Rotation about the first edge and scale of the profile.
    closed_generatrix : bool, optional
        Defaults to True for a profile of three or more vertices, False for two.

    Returns
    -------
    Tube

    Examples
    --------
    >>> from ctubes.core.curves import sample_curve
    >>> from ctubes.core.spline import sample_spline
    >>> from ctubes.core.generatrix import regular_polygon
    >>> X = sample_spline(sample_curve("trefoil", 18), 199, closed=True)
    >>> tube = build_tube(X, regular_polygon(3, 0.3))
    >>> tube.vertices.shape, tube.num_strips
    ((199, 3, 3), 3)
    >>> tube.metrics()["max_quad_nonplanarity"] < 1e-10
    True
    """
    X = np.asarray(directrix, dtype=float)
    P = bisector_normals(X) if plane_normals is None else np.asarray(plane_normals, dtype=float)
    a = np.ones(len(X)) if apex is None else np.asarray(apex, dtype=float)
    G0 = place_generatrix(X, profile, theta=theta, scale=scale, plane_normals=P, up=up)
    closed = (len(G0) >= 3) if closed_generatrix is None else bool(closed_generatrix)
    V = construct(X, G0, P, a)
    meta = {"profile_orientation": "ccw" if signed_area(profile) > 0 else "cw"} if closed else {}
    return Tube(directrix=X, vertices=V, plane_normals=P, apex=a, closed_generatrix=closed, meta=meta)
