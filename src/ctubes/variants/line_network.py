"""Line-network generatrices (Fig. 20): a generatrix that is any graph in the first plane.

Algorithm 1 only ever moves vertices, so a generatrix given as vertices plus edges is
swept exactly like a polygon: every vertex becomes a gluing curve. Each edge ``(u, v)``
of the graph then sweeps one developable strip between gluing curves ``u`` and ``v``;
its quads are planar for the same reason as a polygon's (consecutive gluing edges of
one step all meet in the step's cone apex). Vertices may be shared by any number of
strips, so the surface is non-manifold where three or more edges meet.

A polygon is the special case ``edges = [(i, i + 1 mod N)]``: a tube's ``generatrix_edges``
(:class:`ctubes.core.tube.SweptShape`) are the graph's edges here, and the consecutive vertices
there, so one face builder (:mod:`ctubes.core.faces`) serves both.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ctubes.core.construction import construct
from ctubes.core.faces import edge_faces, edge_strips, validate_edges
from ctubes.core.generatrix import place_generatrix, regular_polygon
from ctubes.core.metrics import quad_nonplanarity
from ctubes.core.mtube import bisector_normals
from ctubes.core.tube import SweptShape
from ctubes.core.unroll import unroll_strip
from ctubes.errors import InvalidInputError
from ctubes.io.atomic import atomic_write
from ctubes.io.mesh import obj_lines, tube_mesh

__all__ = [
    "build_network_tube", "hollow_beam_profile", "network_faces", "network_mesh", "network_strips", "NetworkTube",
    "unroll_network", "validate_edges", "vertex_degrees", "write_network_obj",
]

# The face builder is the core's (one for every tube); these names are kept for compatibility.
network_faces = edge_faces
network_strips = edge_strips


def vertex_degrees(edges, num_vertices: int) -> np.ndarray:
    """Number of strips meeting at each gluing curve: ``(N,)`` int array (3 or more is non-manifold)."""
    e = validate_edges(edges, num_vertices)
    return np.bincount(e.ravel(), minlength=num_vertices)


@dataclass(frozen=True)
class NetworkTube(SweptShape):
    """A C-tube whose generatrix is a graph.

    Attributes
    ----------
    directrix : (M, 3) float array
    vertices : (M, N, 3) float array
        Gluing curves, ``vertices[j, i] = G_i(t_j)``.
    edges : (E, 2) int array
        Generatrix graph; edge ``e`` sweeps strip ``e``.
    plane_normals : (M, 3) or (M, N, 3) float array
    apex : (M,) float array
    """

    directrix: np.ndarray
    vertices: np.ndarray
    edges: np.ndarray
    plane_normals: np.ndarray
    apex: np.ndarray
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def generatrix_edges(self) -> np.ndarray:
        """The graph's edges: strip ``e`` lies between gluing curves ``edges[e]``."""
        return self.edges

    def degrees(self) -> np.ndarray:
        """See :func:`vertex_degrees`."""
        return vertex_degrees(self.edges, self.N)

    def metrics(self) -> dict:
        """Planarity of every quad, strip count and the largest number of strips sharing a gluing curve."""
        faces, _ = self.faces()
        return {
            "M": self.M,
            "N": self.N,
            "strips": self.num_strips,
            "max_quad_nonplanarity": float(quad_nonplanarity(self.vertices.reshape(-1, 3)[faces]).max()),
            "max_strips_per_gluing_curve": int(self.degrees().max()),
        }


def build_network_tube(directrix, profile, edges, plane_normals=None, apex=None, theta: float = 0.0,
                       scale: float = 1.0, up=None) -> NetworkTube:
    """Sweep a generatrix graph along a directrix (Algorithm 1 on its vertices).

    Parameters
    ----------
    directrix : (M, 3) float array
    profile : (N, 2) or (N, 3) float array
        Graph vertices in the first plane, placed as by :func:`ctubes.place_generatrix`.
    edges : (E, 2) int array
    plane_normals : (M, 3) or (M, N, 3) float array, optional
        Defaults to the bisecting planes (an M-tube).
    apex : (M,) float array, optional
        Defaults to ones.
    theta, scale, up
        See :func:`ctubes.place_generatrix`.

    Returns
    -------
    NetworkTube

    Examples
    --------
    >>> import ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("helix", 8), 60, closed=False)
    >>> profile, edges = hollow_beam_profile(4, 0.3, 0.18)
    >>> net = build_network_tube(X, profile, edges)
    >>> m = net.metrics()
    >>> m["strips"], m["max_strips_per_gluing_curve"], m["max_quad_nonplanarity"] < 1e-10
    (12, 3, True)
    """
    X = np.asarray(directrix, dtype=float)
    prof = np.asarray(profile, dtype=float)
    e = validate_edges(edges, prof.shape[0] if prof.ndim == 2 else 0)
    P = bisector_normals(X) if plane_normals is None else np.asarray(plane_normals, dtype=float)
    a = np.ones(len(X)) if apex is None else np.asarray(apex, dtype=float)
    G0 = place_generatrix(X, prof, theta=theta, scale=scale, plane_normals=P, up=up)
    V = construct(X, G0, P, a)
    return NetworkTube(directrix=X, vertices=V, edges=e, plane_normals=P, apex=a)


def hollow_beam_profile(sides: int = 4, outer: float = 1.0, inner: float = 0.6, supports: str = "radial",
                        phase: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fig. 20's double-layer hollow beam: two concentric regular polygons joined by supports.

    Parameters
    ----------
    sides : int
        Polygon sides, at least 3.
    outer, inner : float
        Circumradii, ``outer > inner > 0``.
    supports : {"radial", "zigzag"}
        ``"radial"`` joins corner ``k`` of both layers (every vertex meets 3 strips);
        ``"zigzag"`` also joins inner corner ``k`` to outer corner ``k + 1`` (4 strips at each vertex).
    phase : float, optional
        Rotation of both polygons; defaults to ``pi / sides`` (a flat side at the bottom).

    Returns
    -------
    vertices : (2 * sides, 2) float array
        Outer corners, then inner corners, counter-clockwise.
    edges : (E, 2) int array
        Outer ring, inner ring, supports.
    """
    if not (isinstance(sides, int | np.integer) and sides >= 3):
        raise InvalidInputError(f"sides: expected an integer >= 3, received {sides!r}")
    if not (np.isfinite(outer) and np.isfinite(inner) and outer > inner > 0):
        raise InvalidInputError(f"outer, inner: expected outer > inner > 0, received {outer!r}, {inner!r}")
    if supports not in ("radial", "zigzag"):
        raise InvalidInputError(f"supports: expected 'radial' or 'zigzag', received {supports!r}")
    phase = np.pi / sides if phase is None else float(phase)
    n = int(sides)
    verts = np.vstack([regular_polygon(n, outer, phase), regular_polygon(n, inner, phase)])
    k = np.arange(n)
    ring = np.stack([k, (k + 1) % n], axis=1)
    edges = [ring, ring + n, np.stack([k, k + n], axis=1)]
    if supports == "zigzag":
        edges.append(np.stack([k + n, (k + 1) % n], axis=1))
    return verts, np.vstack(edges)


def network_mesh(tube: NetworkTube) -> tuple[np.ndarray, np.ndarray, list[tuple[str, int, int]]]:
    """Points ``(M N, 3)``, quads and per-strip face ranges ``(name, start, stop)``; see :func:`ctubes.io.tube_mesh`."""
    points, faces, groups = tube_mesh(tube)
    return points, np.asarray(faces, dtype=np.int64).reshape(-1, 4), groups


def write_network_obj(path, tube: NetworkTube, directrix: bool = True, precision: int | None = None) -> None:
    """Write a network tube as OBJ: shared vertices, one group per strip, optional directrix polyline.

    Gluing curves shared by several strips are single vertices, so the file keeps the
    graph's non-manifold topology (:func:`ctubes.io.read_obj_groups` reads it back).
    """
    points, faces, groups = tube_mesh(tube)
    header = ["# ctubes C-tube with a line-network generatrix: one group per developable strip",
              f"# strips {tube.num_strips}", "# edges " + " ".join(f"{u}-{v}" for u, v in tube.edges)]
    lines = obj_lines(points, faces, groups, header, tube.directrix if directrix else None, precision)
    with atomic_write(path) as f:
        f.write("\n".join(lines) + "\n")


def unroll_network(tube: NetworkTube) -> list[np.ndarray]:
    """Flat rulings of every strip, ``(M, 2, 2)`` each, by :func:`ctubes.core.unroll.unroll_strip`."""
    return [unroll_strip(s) for s in tube.strips()]
