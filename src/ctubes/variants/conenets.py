"""Double cone-nets (Appendix D) and families of torsion-free support structures (Appendix C).

Double cone-nets. The support strip of gluing curve ``i`` (the rulings from ``X_j`` to
``G[j, i]``) becomes a cone with apex ``V_i``, or a cylinder when ``V_i`` is at infinity,
by taking each construction plane ``Pi_i(t_j)`` from the bundle of planes through the
axis ``X_j V_i``. Why this works: ``G[j-1, i]`` lies on line ``X_{j-1} V_i`` and the cone
apex of step ``j`` on line ``X_{j-1} X_j``, so the line of eq. (1) lies in the plane
``(X_{j-1}, X_j, V_i)``, and it meets any plane of the bundle on the line ``X_j V_i``.
Then ruling ``(G[j, s], G[j, s+1])`` of boundary strip ``s`` lies in the plane
``(X_j, V_s, V_{s+1})``, which contains the line ``V_s V_{s+1}``; two consecutive rulings
span a planar quad, whose plane meets that line in one point, so every ruling of the
strip passes through that same point: the boundary strips are cones (or cylinders) too.

Apices are homogeneous ``(N, 4)`` points: ``(x, y, z, 1)`` a real apex, ``(u, v, w, 0)``
the point at infinity in direction ``(u, v, w)`` (a cylinder).

Second directrix (Appendix C). The same discrete C-tube comes from another directrix
``X~`` whose edge lines pass through the same cone apices ``C_j`` (an edge of regression
of another PQ strip through them), with apex values ``a~`` that keep ``C_j`` and planes
``Pi~_i(t_j)`` through ``X~_j`` and ``G[j, i]``. Its node axes ``X~_j G[j, i]`` form a
different torsion-free support structure.
"""

from __future__ import annotations

import numpy as np

from ctubes._validate import as_float_array
from ctubes.core.construction import construct
from ctubes.core.mtube import bisector_normals
from ctubes.errors import DegenerateConstructionError, InvalidInputError
from ctubes.tolerances import DEGENERATE_RTOL, TINY

__all__ = [
    "conical_generatrix", "conical_plane_normals", "double_cone_net", "homogeneous_apices", "node_axes",
    "ruling_concurrency", "second_directrix", "support_apex_residual", "torsion_residual",
]


def homogeneous_apices(apices) -> np.ndarray:
    """Apices as unit-scaled homogeneous points ``(N, 4)``: ``(N, 3)`` points get ``w = 1``.

    Examples
    --------
    >>> homogeneous_apices([[0, 0, 5], [1, 0, 0, 0]]).tolist()
    [[0.0, 0.0, 5.0, 1.0], [1.0, 0.0, 0.0, 0.0]]
    """
    try:
        rows = [np.asarray(v, dtype=float) for v in apices]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"apices: expected (N, 3) points or (N, 4) homogeneous points ({exc})") from None
    out = []
    for k, v in enumerate(rows):
        if v.shape == (3,):
            v = np.r_[v, 1.0]
        if v.shape != (4,) or not np.isfinite(v).all():
            raise InvalidInputError(f"apices: entry {k} must be a finite point (3,) or homogeneous point (4,), "
                                    f"received {v.tolist()}")
        if v[3] == 0 and np.linalg.norm(v[:3]) == 0:
            raise InvalidInputError(f"apices: entry {k} is the zero vector, which is no point")
        out.append(v / v[3] if v[3] != 0 else v / np.linalg.norm(v[:3]))
    if not out:
        raise InvalidInputError("apices: expected at least one apex")
    return np.array(out)


def _axis_directions(X: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Unit directions from ``X_j`` towards apex ``i``: ``(M, N, 3)``."""
    finite = H[:, 3] != 0
    D = np.where(finite[None, :, None], H[None, :, :3] - X[:, None, :], H[None, :, :3])
    norms = np.linalg.norm(D, axis=-1)
    bad = np.argwhere(norms <= 1e-12 * max(1.0, float(np.abs(X).max())))
    if bad.size:
        j, i = (int(v) for v in bad[0])
        raise DegenerateConstructionError("cone apex coincides with a directrix vertex", j=j, i=i)
    return D / norms[..., None]


def conical_plane_normals(directrix, apices, base_normals=None) -> np.ndarray:
    """Construction-plane normals from the bundles through the axes ``X_j V_i`` (Appendix D).

    Of all planes containing the axis, the one whose normal is closest to the base
    normal (default: the bisecting planes) is taken.

    Parameters
    ----------
    directrix : (M, 3) float array
    apices : (N, 3) or (N, 4) float array
        Support-strip apices ``V_i``, homogeneous rows for apices at infinity.
    base_normals : (M, 3) or (M, N, 3) float array, optional

    Returns
    -------
    (M, N, 3) float array of unit normals, each orthogonal to its axis.
    """
    X = as_float_array("directrix", directrix, ("M", 3), min_sizes={0: 2})
    H = homogeneous_apices(apices)
    M, N = len(X), len(H)
    B = bisector_normals(X) if base_normals is None else np.asarray(base_normals, dtype=float)
    if B.shape not in {(M, 3), (M, N, 3)}:
        raise InvalidInputError(f"base_normals: expected shape ({M}, 3) or ({M}, {N}, 3), received {B.shape}")
    B = np.broadcast_to(B[:, None, :] if B.ndim == 2 else B, (M, N, 3))
    A = _axis_directions(X, H)
    Pn = B - A * np.sum(A * B, axis=-1, keepdims=True)
    norms = np.linalg.norm(Pn, axis=-1)
    bad = np.argwhere(norms <= 1e-9 * np.linalg.norm(B, axis=-1))
    if bad.size:
        j, i = (int(v) for v in bad[0])
        raise DegenerateConstructionError("the axis towards the apex is parallel to the base normal, so the "
                                          "plane bundle through it contains the directrix direction", j=j, i=i)
    return Pn / norms[..., None]


def conical_generatrix(directrix, apices, lengths) -> np.ndarray:
    """First cross-section on the axes: ``G[0, i] = X_0 + lengths[i] * (unit direction towards V_i)``.

    Parameters
    ----------
    directrix : (M, 3) float array
    apices : (N, 3) or (N, 4) float array
    lengths : (N,) float array
        Signed distances from ``X_0`` along the axes (non-zero).

    Returns
    -------
    (N, 3) float array
    """
    X = as_float_array("directrix", directrix, ("M", 3), min_sizes={0: 2})
    H = homogeneous_apices(apices)
    lengths = as_float_array("lengths", lengths, (len(H),))
    if (lengths == 0).any():
        raise InvalidInputError("lengths: a generatrix vertex on the directrix gives a degenerate support strip")
    return X[0] + lengths[:, None] * _axis_directions(X[:1], H)[0]


def double_cone_net(directrix, apices, lengths, apex=None, base_normals=None) -> np.ndarray:
    """A double cone-net: a C-tube whose support strips are cones/cylinders with apices ``V_i`` (Appendix D).

    Parameters
    ----------
    directrix : (M, 3) float array
    apices : (N, 3) or (N, 4) float array
        ``V_i`` (homogeneous rows with ``w = 0`` for cylinders).
    lengths : (N,) float array
        See :func:`conical_generatrix`.
    apex : (M,) float array, optional
        Apex-locating function; defaults to ones.
    base_normals : (M, 3) or (M, N, 3) float array, optional
        See :func:`conical_plane_normals`.

    Returns
    -------
    vertices : (M, N, 3) float array
        Use it with an open generatrix (``N - 1`` strips) or a closed one (``N`` strips).

    Examples
    --------
    >>> import ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("helix", 6), 30, closed=False)
    >>> V = double_cone_net(X, [[0, 0, 8], [0, 0, 0, 1.0], [3, 3, -6]], [0.3, 0.4, 0.3])
    >>> bool(ruling_concurrency(V, closed_generatrix=False).max() < 1e-9)
    True
    """
    X = as_float_array("directrix", directrix, ("M", 3), min_sizes={0: 2})
    P = conical_plane_normals(X, apices, base_normals)
    G0 = conical_generatrix(X, apices, lengths)
    return construct(X, G0, P, apex)


def _normalized(points: np.ndarray) -> tuple[np.ndarray, float]:
    P = points.reshape(-1, 3)
    centre = P.mean(axis=0)
    scale = float(np.linalg.norm(np.ptp(P, axis=0))) or 1.0
    return (points - centre) / scale, scale


def _line_meets(a1, d1, a2, d2):
    """Homogeneous unit 4-vectors of the meeting points of coplanar lines (``w = 0``: parallel)."""
    n = np.cross(d1, d2)
    n2 = np.sum(n * n, axis=-1)
    c = np.sum(np.cross(a2 - a1, d2) * n, axis=-1)
    H = np.concatenate([n2[..., None] * a1 + c[..., None] * d1, n2[..., None]], axis=-1)
    norm = np.linalg.norm(H, axis=-1)
    parallel = norm <= 1e-14
    H = np.where(parallel[..., None], np.concatenate([d1, np.zeros_like(n2)[..., None]], axis=-1), H)
    return H / np.linalg.norm(H, axis=-1, keepdims=True)


def _incidence(a, d, H):
    """Distance-like residual of lines ``(a, d)`` from homogeneous unit points ``H`` (0 when incident)."""
    return np.linalg.norm(np.cross(H[..., :3] - H[..., 3:] * a, d), axis=-1)


def ruling_concurrency(vertices, closed_generatrix: bool = True) -> np.ndarray:
    """How far each boundary strip is from a cone or cylinder: its rulings meet in one (maybe ideal) point.

    For every strip the meeting point of its two middle rulings is taken (a point at
    infinity if they are parallel) and each ruling's residual from it is measured
    (coordinates normalized by the bounding-box diagonal). Any C-tube has consecutive
    rulings meeting (its quads are planar); only a double cone-net has them all meet in one point.

    Parameters
    ----------
    vertices : (M, N, 3) float array
    closed_generatrix : bool

    Returns
    -------
    (S,) float array, one value per strip: 0 for a cone or cylinder.
    """
    V = np.asarray(vertices, dtype=float)
    if V.ndim != 3 or V.shape[2] != 3 or V.shape[0] < 3 or V.shape[1] < 2:
        raise InvalidInputError(f"vertices: expected shape (M, N, 3) with M >= 3, N >= 2, received {V.shape}")
    V, _ = _normalized(V)
    M, N, _ = V.shape
    S = N if closed_generatrix else N - 1
    s = np.arange(S)
    a, b = V[:, s], V[:, (s + 1) % N]  # (M, S, 3)
    d = b - a
    length = np.linalg.norm(d, axis=-1)
    bad = np.argwhere(length <= 1e-12)
    if bad.size:
        j, i = (int(v) for v in bad[0])
        raise DegenerateConstructionError("ruling of zero length: the strip has no direction there", j=j, i=i)
    d = d / length[..., None]
    j = M // 2 - 1
    H = _line_meets(a[j], d[j], a[j + 1], d[j + 1])  # (S, 4)
    return _incidence(a, d, H[None]).max(axis=0)


def support_apex_residual(vertices, directrix, apices) -> np.ndarray:
    """Largest residual of support rulings ``X_j G[j, i]`` from apex ``V_i``: ``(N,)``, 0 for cones/cylinders."""
    V = np.asarray(vertices, dtype=float)
    X = np.asarray(directrix, dtype=float)
    H = homogeneous_apices(apices)
    stacked, scale = _normalized(np.concatenate([V, X[:, None, :]], axis=1))
    centre = np.concatenate([V, X[:, None, :]], axis=1).reshape(-1, 3).mean(axis=0)
    Vn, Xn = stacked[:, :-1], stacked[:, -1]
    Hn = np.where(H[:, 3:] != 0, np.c_[(H[:, :3] - centre) / scale, np.ones(len(H))], H)
    Hn = Hn / np.linalg.norm(Hn, axis=1, keepdims=True)
    d = Vn - Xn[:, None, :]
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return _incidence(Xn[:, None, :], d, Hn[None]).max(axis=0)


def second_directrix(vertices, directrix, apex, plane_normals, start, steps=None):
    """Another directrix, apex function and planes that give the same C-tube (Appendix C, Fig. 24).

    ``X~_j = X~_{j-1} + mu_j W_j`` with ``W_j = (X_j - X_{j-1}) + (1 - a_j)(X_{j-1} - X~_{j-1})``,
    the direction from ``X~_{j-1}`` to the cone apex ``C_j`` of step ``j`` (scaled so that
    apices at infinity need no special case); ``a~_j = 1 - mu_j (1 - a_j)`` keeps ``C_j``;
    the planes ``Pi~_i(t_j)`` are the original ones turned about ``X~_j`` to contain ``G[j, i]``.

    Parameters
    ----------
    vertices : (M, N, 3) float array
        The C-tube, ``construct(directrix, vertices[0], plane_normals, apex)``.
    directrix : (M, 3) float array
    apex : (M,) float array
    plane_normals : (M, 3) or (M, N, 3) float array
    start : (3,) float array
        ``X~_0``; it must lie off the lines from the gluing-curve vertices ``G[0, i]``.
    steps : (M,) float array, optional
        ``mu_j`` (``steps[0]`` unused). Defaults to the values that keep ``X~_j`` closest to
        ``X_j + (start - X_0)``.

    Returns
    -------
    directrix : (M, 3) float array
    plane_normals : (M, N, 3) float array
    apex : (M,) float array

    Examples
    --------
    >>> import ctubes
    >>> X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 12), 80, closed=True)
    >>> a = 1 + 0.05 * np.sin(np.linspace(0, 2 * np.pi, 80))
    >>> tube = ctubes.build_tube(X, ctubes.regular_polygon(4, 0.3), apex=a)
    >>> Y, P, b = second_directrix(tube.vertices, X, a, tube.plane_normals, X[0] + [0, 0.05, 0.1])
    >>> bool(np.abs(ctubes.construct(Y, tube.vertices[0], P, b) - tube.vertices).max() < 1e-9)
    True
    """
    V = as_float_array("vertices", vertices, ("M", "N", 3))
    M, N, _ = V.shape
    X = as_float_array("directrix", directrix, (M, 3))
    a = as_float_array("apex", apex, (M,))
    P = np.asarray(plane_normals, dtype=float)
    if P.shape not in {(M, 3), (M, N, 3)}:
        raise InvalidInputError(f"plane_normals: expected shape ({M}, 3) or ({M}, {N}, 3), received {P.shape}")
    P = np.broadcast_to(P[:, None, :] if P.ndim == 2 else P, (M, N, 3))
    Y0 = as_float_array("start", start, (3,))
    mu = None if steps is None else as_float_array("steps", steps, (M,))
    offset = Y0 - X[0]
    size = float(np.linalg.norm(np.ptp(V.reshape(-1, 3), axis=0))) or 1.0
    Y = np.empty_like(X)
    Y[0] = Y0
    b = a.copy()
    for j in range(1, M):
        W = (X[j] - X[j - 1]) + (1.0 - a[j]) * (X[j - 1] - Y[j - 1])
        w2 = float(W @ W)
        if w2 <= (DEGENERATE_RTOL * size) ** 2:
            raise DegenerateConstructionError("the new directrix vertex coincides with the cone apex of the next "
                                              "step; choose another start", j=j)
        m = float(W @ (X[j] + offset - Y[j - 1]) / w2) if mu is None else float(mu[j])
        Y[j] = Y[j - 1] + m * W
        b[j] = 1.0 - m * (1.0 - a[j])
    R = V - Y[:, None, :]
    lengths = np.linalg.norm(R, axis=-1)
    bad = np.argwhere(lengths <= DEGENERATE_RTOL * size)
    if bad.size:
        j, i = (int(v) for v in bad[0])
        raise DegenerateConstructionError("the new directrix passes through a gluing-curve vertex", j=j, i=i)
    R = R / lengths[..., None]
    Q = P - R * np.sum(P * R, axis=-1, keepdims=True)
    qn = np.linalg.norm(Q, axis=-1)
    bad = np.argwhere(qn <= 1e-9)
    if bad.size:
        j, i = (int(v) for v in bad[0])
        raise DegenerateConstructionError("the original plane normal is parallel to the new node axis", j=j, i=i)
    return Y, Q / qn[..., None], b


def node_axes(vertices, directrix) -> np.ndarray:
    """Node axes of the support structure, lines ``X_j G[j, i]`` (Appendix C): ``(M, N, 2, 3)`` endpoint pairs."""
    V = np.asarray(vertices, dtype=float)
    X = np.asarray(directrix, dtype=float)
    return np.stack([np.broadcast_to(X[:, None, :], V.shape), V], axis=2)


def torsion_residual(vertices, directrix) -> float:
    """Largest non-coplanarity of consecutive node axes ``(X_j, G[j, i])``, ``(X_{j+1}, G[j+1, i])``.

    The volume of the tetrahedron of the two axes over the product of the axes' and the
    directrix edge's lengths: 0 for a torsion-free support structure.
    """
    V = np.asarray(vertices, dtype=float)
    X = np.asarray(directrix, dtype=float)
    u = V[:-1] - X[:-1, None, :]
    v = V[1:] - X[1:, None, :]
    e = np.broadcast_to((X[1:] - X[:-1])[:, None, :], u.shape)
    vol = np.abs(np.einsum("jik,jik->ji", np.cross(u, v), e))
    norm = np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1) * np.linalg.norm(e, axis=-1)
    return float((vol / np.maximum(norm, TINY)).max())
