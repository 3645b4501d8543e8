"""Rigid folding of foldable M-tubes (Fig. 19): discrete M-tubes with rhombic cross-sections.

A rigid folding motion keeps every quad congruent to its original: its four edges and
both diagonals keep their lengths (six distances fix four points up to isometry, so the
quads also stay planar). Discrete M-tubes with a rhombic generatrix along a zig-zag
directrix are rigid- and flat-foldable (section 5, after Tachi 2011 and Filipov et al.
2015): one fold parameter drives them from the designed state to a flat one.

The motion is traced numerically, for any quad mesh: the state is every vertex, the
constraints are the squared lengths of all quad edges and diagonals and the quads'
volumes (distances alone keep planarity only to the square root of their accuracy),
and six gauge conditions on one cross-section remove the rigid motions. The remaining
one-parameter family is traced by pseudo-arclength continuation (tangent predictor,
Gauss-Newton corrector to ``tol``); the fold parameter, the signed length of one
cross-section diagonal, is solved for exactly at the requested values.

For a planar zig-zag the motion is known in closed form (each joint keeps
``w tan(beta)`` where ``w`` is the in-plane half-diagonal of the rhombus and ``2 beta``
the turning angle), which the tests use as an independent check.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg
from PIL import Image

from ctubes._threads import single_threaded_blas
from ctubes.core.intersections import self_intersections
from ctubes.core.metrics import quad_nonplanarity, strip_faces
from ctubes.core.mtube import transport
from ctubes.core.tube import Tube
from ctubes.errors import InvalidInputError
from ctubes.io.atomic import atomic_write_bytes
from ctubes.viz.render import render_tube

__all__ = [
    "flatness", "fold_lobes", "folding_motion", "folding_summary", "FoldingMotion", "max_face_nonplanarity",
    "motion_self_intersections", "quad_bars", "render_folding", "rhombic_profile", "rigidity_error", "split_lobes",
    "zigzag_directrix",
]


def rhombic_profile(side: float = 1.0, angle: float = np.pi / 2) -> np.ndarray:
    """Rhombus with given side and interior angle at vertex 0, diagonals on the axes, CCW: ``(4, 2)``.

    Examples
    --------
    >>> np.round(rhombic_profile(1.0, np.pi / 2), 6).tolist()
    [[0.707107, 0.0], [0.0, 0.707107], [-0.707107, 0.0], [-0.0, -0.707107]]
    """
    if not (np.isfinite(side) and side > 0):
        raise InvalidInputError(f"side: expected a positive length, received {side!r}")
    if not (0 < angle < np.pi):
        raise InvalidInputError(f"angle: expected an interior angle in (0, pi), received {angle!r}")
    w, h = side * np.cos(angle / 2), side * np.sin(angle / 2)
    return np.array([[w, 0.0], [0.0, h], [-w, 0.0], [-0.0, -h]])


def zigzag_directrix(polyline, amplitude: float, direction=None) -> np.ndarray:
    """Zig-zag polyline around a polyline: vertex ``j`` offset by ``(-1)^j amplitude`` along a transported normal.

    Parameters
    ----------
    polyline : (M, 3) float array
        A closed polyline repeats its first vertex at the end and needs an odd ``M``
        (an even number of edges) so the zig-zag closes.
    amplitude : float
    direction : (3,) float array, optional
        Initial offset direction, projected orthogonal to the first edge and carried
        along by the rotation-minimizing transport; defaults to one orthogonal to the first edge.

    Returns
    -------
    (M, 3) float array
    """
    X = np.asarray(polyline, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3 or len(X) < 3:
        raise InvalidInputError(f"polyline: expected shape (M, 3) with M >= 3, received {X.shape}")
    closed = bool(np.allclose(X[0], X[-1]))
    if closed and len(X) % 2 == 0:
        raise InvalidInputError(f"polyline: a closed zig-zag needs an even number of edges, received {len(X) - 1}")
    e = X[1] - X[0]
    e /= np.linalg.norm(e)
    d = np.cross(e, [0.0, 0.0, 1.0]) if direction is None else np.asarray(direction, dtype=float)
    if np.linalg.norm(d - e * (d @ e)) < 1e-9:
        d = np.cross(e, [1.0, 0.0, 0.0])
    d = d - e * (d @ e)
    U_edge = transport(X, d / np.linalg.norm(d), closed=False)
    # Per vertex: the mean of the incident edges' transported normals (one edge at the ends).
    U = np.vstack([U_edge[:1], U_edge[:-1] + U_edge[1:], U_edge[-1:]])
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    sign = np.where(np.arange(len(X)) % 2 == 0, 1.0, -1.0)
    Z = X + amplitude * sign[:, None] * U
    if closed:
        Z[-1] = Z[0]
    return Z


def quad_bars(M: int, N: int, closed_generatrix: bool = True) -> np.ndarray:
    """Vertex pairs whose distances fix every quad's shape: edges and both diagonals, ``(B, 2)`` unique."""
    faces, _ = strip_faces(M, N, closed_generatrix)
    pairs = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 3]], faces[:, [3, 0]],
                            faces[:, [0, 2]], faces[:, [1, 3]]])
    return np.unique(np.sort(pairs, axis=1), axis=0)


def rigidity_error(reference, vertices, closed_generatrix: bool = True) -> float:
    """Largest change of a quad edge or diagonal length relative to the reference's bounding-box diagonal."""
    A, B = np.asarray(reference, dtype=float), np.asarray(vertices, dtype=float)
    if A.shape != B.shape or A.ndim != 3:
        raise InvalidInputError(f"vertices: expected shape {A.shape} like the reference, received {B.shape}")
    M, N, _ = A.shape
    bars = quad_bars(M, N, closed_generatrix)
    a, b = A.reshape(-1, 3), B.reshape(-1, 3)
    la = np.linalg.norm(a[bars[:, 0]] - a[bars[:, 1]], axis=1)
    lb = np.linalg.norm(b[bars[:, 0]] - b[bars[:, 1]], axis=1)
    return float(np.abs(la - lb).max() / np.linalg.norm(np.ptp(a, axis=0)))


def flatness(vertices) -> float:
    """Distance of the vertices from their best-fit plane (largest), over the bounding-box diagonal: 0 when flat."""
    P = np.asarray(vertices, dtype=float).reshape(-1, 3)
    Pc = P - P.mean(axis=0)
    n = np.linalg.svd(Pc, full_matrices=False)[2][-1]
    return float(np.abs(Pc @ n).max() / np.linalg.norm(np.ptp(P, axis=0)))


@dataclass(frozen=True)
class FoldingMotion:
    """Sampled rigid folding motion.

    Attributes
    ----------
    frames : (F, M, N, 3) float array
        ``frames[0]`` is the designed state.
    fold : (F,) float array
        Fold parameter: the driving diagonal's length over its designed length (1 to ``end``).
    constraint_error : (F,) float array
        :func:`rigidity_error` of every frame.
    newton_iterations : (F,) int array
    closed_generatrix : bool
    complete : bool
        False when the motion stopped before the last requested fold parameter.
    message : str
    """

    frames: np.ndarray
    fold: np.ndarray
    constraint_error: np.ndarray
    newton_iterations: np.ndarray
    closed_generatrix: bool = True
    complete: bool = True
    message: str = ""


class _System:
    """Constraints of the motion: bar lengths, quad volumes, a rigid gauge on one cross-section, the fold."""

    def __init__(self, x0, M, N, closed, cross_section, diagonal):
        P0 = x0.reshape(-1, 3)
        self.bars = quad_bars(M, N, closed)
        self.L2 = np.sum((P0[self.bars[:, 0]] - P0[self.bars[:, 1]]) ** 2, axis=1)
        self.quads, _ = strip_faces(M, N, closed)
        ring = cross_section * N + np.arange(N)
        self.ring = ring
        self.a, self.b = ring[diagonal[0]], ring[diagonal[1]]
        self.k = ring[next(i for i in range(N) if i not in diagonal)]
        g = P0[self.b] - P0[self.a]
        self.d0 = float(np.linalg.norm(g))
        self.u = g / self.d0
        Pc = P0[ring] - P0[ring].mean(axis=0)
        m = np.linalg.svd(Pc)[2][-1]
        self.m = m - self.u * (m @ self.u)
        self.m /= np.linalg.norm(self.m)
        self.v = np.cross(self.m, self.u)
        self.centre = P0[ring].mean(axis=0)
        # The gauge keeps the ring's centroid, the diagonal's line through it and vertex k's offset from the
        # plane (u, v): six conditions that remove the rigid motions, so the fold parameter can be the signed
        # length (P_b - P_a) . u, smooth through the flat state where the diagonal vanishes.
        self.k_offset = float((P0[self.k] - self.centre) @ self.m)

    def residual_and_jacobian(self, x, target):
        P = x.reshape(-1, 3)
        n = P.size
        rows = []
        d = P[self.bars[:, 0]] - P[self.bars[:, 1]]
        J_bar = np.zeros((len(self.bars), n))
        r_bar = np.sum(d * d, axis=1) - self.L2
        idx = np.arange(len(self.bars))
        for c in range(3):
            J_bar[idx, 3 * self.bars[:, 0] + c] = 2 * d[:, c]
            J_bar[idx, 3 * self.bars[:, 1] + c] = -2 * d[:, c]
        rows.append((r_bar, J_bar))
        q = P[self.quads]
        e1, e2, e3 = q[:, 1] - q[:, 0], q[:, 2] - q[:, 0], q[:, 3] - q[:, 0]
        r_vol = np.einsum("fk,fk->f", e1, np.cross(e2, e3))
        g1, g2, g3 = np.cross(e2, e3), np.cross(e3, e1), np.cross(e1, e2)
        grads = [-(g1 + g2 + g3), g1, g2, g3]
        J_vol = np.zeros((len(self.quads), n))
        idx = np.arange(len(self.quads))
        for corner in range(4):
            for c in range(3):
                J_vol[idx, 3 * self.quads[:, corner] + c] += grads[corner][:, c]
        rows.append((r_vol, J_vol))
        J_g = np.zeros((7, n))
        centre = P[self.ring].mean(axis=0)
        for c in range(3):
            J_g[c, 3 * self.ring + c] = 1.0 / len(self.ring)
        g = P[self.b] - P[self.a]
        for row, w in ((3, self.m), (4, self.v), (6, self.u)):
            J_g[row, 3 * self.b:3 * self.b + 3] = w
            J_g[row, 3 * self.a:3 * self.a + 3] = -w
        J_g[5, 3 * self.k:3 * self.k + 3] = self.m
        for c in range(3):
            J_g[5, 3 * self.ring + c] -= self.m[c] / len(self.ring)
        r_g = np.r_[centre - self.centre, g @ self.m, g @ self.v, (P[self.k] - centre) @ self.m - self.k_offset,
                    g @ self.u - target * self.d0]
        rows.append((r_g, J_g))
        return np.concatenate([r for r, _ in rows]), np.vstack([J for _, J in rows])

    def fold(self, x):
        """Signed driving-diagonal length over its designed length."""
        P = x.reshape(-1, 3)
        return (P[self.b] - P[self.a]) @ self.u / self.d0


def _newton(x, system, tol, max_iterations, extra=None, fold=None):
    """Gauss-Newton on the constraints plus either a fixed fold value or a linear condition ``(a, x_ref)``."""
    for it in range(max_iterations + 1):
        r, J = system.residual_and_jacobian(x, 0.0 if fold is None else fold)
        if fold is None:
            r, J = r[:-1], J[:-1]
        if extra is not None:
            a, x_ref = extra
            r, J = np.r_[r, a @ (x - x_ref)], np.vstack([J, a])
        if np.abs(r).max() <= tol:
            return x, it
        if it == max_iterations or not np.isfinite(r).all():
            break
        x = x + scipy.linalg.lstsq(J, -r, cond=1e-13, lapack_driver="gelsy")[0]
    return None, max_iterations


def _tangent(x, system, previous):
    """Unit tangent of the one-parameter motion at ``x``, oriented like ``previous``."""
    _, J = system.residual_and_jacobian(x, 0.0)
    J = J[:-1]
    t = scipy.linalg.lstsq(np.vstack([J, previous]), np.r_[np.zeros(len(J)), 1.0], cond=1e-13,
                           lapack_driver="gelsy")[0]
    return t / np.linalg.norm(t)


def _continue(x0, system, s, tol, max_iterations, initial_step, max_step, max_steps, turn_back=0.02):
    # Pseudo-arclength continuation: the fold parameter need not be monotone along the path, and a
    # joint folding up quickly only shortens the steps. Requested fold values are solved exactly where
    # the path crosses them.
    _, J0 = system.residual_and_jacobian(x0, 1.0)
    tangent = -_tangent(x0, system, J0[-1])  # towards a shorter driving diagonal
    states, iterations = [x0], [0]
    x, fold_x, h, k, steps = x0, 1.0, initial_step, 1, 0
    lowest, turned = 1.0, False
    for steps in range(1, max_steps + 1):  # noqa: B007  (steps is reported below)
        if k == len(s):
            break
        if fold_x > lowest + turn_back:
            turned = True  # a limit point: the diagonal cannot shrink further along this motion
            break
        pred = x + h * tangent
        y, it = _newton(pred, system, tol, max_iterations, extra=(tangent, pred))
        if y is None:
            h *= 0.5
            if h < 1e-9:
                break
            continue
        fold_y = float(system.fold(y))
        while k < len(s) and (fold_y - s[k]) * (fold_x - s[k]) <= 0:
            w = (fold_x - s[k]) / (fold_x - fold_y) if fold_x != fold_y else 1.0
            z, it_k = _newton(x + w * (y - x), system, tol, max_iterations, fold=s[k])
            if z is None:
                break
            states.append(z)
            iterations.append(it_k)
            k += 1
        tangent = _tangent(y, system, tangent)
        x, fold_x = y, fold_y
        lowest = min(lowest, fold_x)
        h = min(h * (1.5 if it <= 3 else 1.0), max_step)
    complete = k == len(s)
    if complete:
        message = f"reached every fold parameter in {steps} continuation steps"
    elif turned:
        message = (f"the motion turns back at fold {lowest:.4g}, before {s[k]:.4g}: a limit point where the "
                   "driving diagonal cannot shrink further (off a plane, zig-zag joints fold up first)")
    elif steps >= max_steps:
        message = f"gave up after {max_steps} continuation steps at fold {fold_x:.4g} (before {s[k]:.4g})"
    else:
        message = (f"stopped at fold {fold_x:.4g} before {s[k]:.4g}: the motion does not continue (a joint "
                   "folded completely or the path turned back)")
    return states, iterations, complete, message


def folding_motion(tube, fold_parameters=None, *, closed_generatrix: bool | None = None, cross_section: int = 0,
                   diagonal: tuple[int, int] = (1, 3), tol: float = 1e-12,
                   max_iterations: int = 12, initial_step: float = 0.01, max_step: float = 0.05,
                   max_steps: int = 5000) -> FoldingMotion:
    """Trace the rigid folding motion of a quad-strip tube, driven by one cross-section diagonal.

    Parameters
    ----------
    tube : Tube or (M, N, 3) float array
    fold_parameters : (F,) float array, optional
        Decreasing values from 1 (the designed state): the driving diagonal's signed length,
        along its designed direction, as a fraction of its designed length. Defaults to 41
        equal steps to 0 (flat for a rhombic cross-section); negative values fold through.
    closed_generatrix : bool, optional
        Required for array input.
    cross_section : int
        Index ``j`` of the cross-section holding the driving diagonal.
    diagonal : (int, int)
        Generatrix indices of the driving diagonal (for a rhombus, ``(0, 2)`` or ``(1, 3)``).
    tol : float
        Largest residual of a squared length or quad volume, in units of the bounding-box diagonal.
    max_iterations : int
        Gauss-Newton iterations per step.
    initial_step, max_step : float
        Continuation step lengths, in units of the bounding-box diagonal (all vertices together).
    max_steps : int
        Continuation steps before giving up.

    Returns
    -------
    FoldingMotion
        A motion that cannot continue (a joint folds completely, or the tube is not
        rigid-foldable) ends early with ``complete=False`` and a message.

    Examples
    --------
    >>> import ctubes
    >>> X = zigzag_directrix(np.c_[np.linspace(0, 4, 5), np.zeros(5), np.zeros(5)], 0.3)
    >>> tube = ctubes.build_tube(X, rhombic_profile(0.2), up=[0, 0, 1])
    >>> motion = folding_motion(tube, np.linspace(1, 0, 9))
    >>> bool(motion.constraint_error.max() < 1e-8), bool(flatness(motion.frames[-1]) < 1e-5)
    (True, True)
    """
    if hasattr(tube, "vertices"):
        V = np.asarray(tube.vertices, dtype=float)
        closed = tube.closed_generatrix if closed_generatrix is None else bool(closed_generatrix)
    else:
        V = np.asarray(tube, dtype=float)
        if closed_generatrix is None:
            raise InvalidInputError("closed_generatrix: required when the tube is given as an (M, N, 3) array")
        closed = bool(closed_generatrix)
    if V.ndim != 3 or V.shape[2] != 3 or V.shape[0] < 2 or V.shape[1] < 3:
        raise InvalidInputError(f"vertices: expected shape (M, N, 3) with M >= 2, N >= 3, received {V.shape}")
    M, N, _ = V.shape
    if not 0 <= cross_section < M:
        raise InvalidInputError(f"cross_section: expected an index in [0, {M}), received {cross_section}")
    if not all(0 <= k < N for k in diagonal) or diagonal[0] == diagonal[1]:
        raise InvalidInputError(f"diagonal: expected two distinct generatrix indices in [0, {N}), "
                                f"received {diagonal}")
    s = np.linspace(1.0, 0.0, 41) if fold_parameters is None else np.asarray(fold_parameters, dtype=float)
    if s.ndim != 1 or len(s) < 2 or s[0] != 1.0 or not (np.diff(s) < 0).all():
        raise InvalidInputError("fold_parameters: expected decreasing values starting at 1, received "
                                f"{np.round(s, 4).tolist()[:6]}...")
    scale = float(np.linalg.norm(np.ptp(V.reshape(-1, 3), axis=0)))
    # Work in units of the bounding-box diagonal so that tol is relative.
    x0 = (V.reshape(-1) - np.tile(V.reshape(-1, 3).mean(axis=0), M * N)) / scale
    system = _System(x0, M, N, closed, cross_section, diagonal)
    # Small dense least squares: a multi-threaded OpenBLAS is ~100x slower here on a loaded machine.
    with single_threaded_blas():
        states, iterations, complete, message = _continue(x0, system, s, tol, max_iterations, initial_step,
                                                          max_step, max_steps)
    frames = np.stack(states).reshape(len(states), M, N, 3) * scale + V.reshape(-1, 3).mean(axis=0)
    errors = np.array([rigidity_error(V, F, closed) for F in frames])
    return FoldingMotion(frames=frames, fold=s[:len(states)], constraint_error=errors,
                         newton_iterations=np.array(iterations), closed_generatrix=closed, complete=complete,
                         message=message)


def max_face_nonplanarity(motion: FoldingMotion) -> float:
    """Largest quad non-planarity over all frames of a motion."""
    F, M, N, _ = motion.frames.shape
    faces, _ = strip_faces(M, N, motion.closed_generatrix)
    return float(max(quad_nonplanarity(fr.reshape(-1, 3)[faces]).max() for fr in motion.frames))


def motion_self_intersections(motion: FoldingMotion) -> list[int]:
    """Intersecting non-adjacent quad pairs in each frame, see :func:`ctubes.core.intersections.self_intersections`."""
    return [len(self_intersections(fr, motion.closed_generatrix, seam_tol=0.0)) for fr in motion.frames]


def split_lobes(vertices, count: int) -> list[np.ndarray]:
    """Split a tube's cross-sections into ``count`` consecutive lobes sharing their end cross-sections.

    ``M - 1`` must be divisible by ``count``; each lobe is ``(M - 1) / count + 1`` cross-sections.
    """
    V = np.asarray(vertices, dtype=float)
    steps = V.shape[0] - 1
    if count < 1 or steps % count:
        raise InvalidInputError(f"count: {steps} directrix edges do not split into {count} equal lobes")
    n = steps // count
    return [V[k * n:(k + 1) * n + 1] for k in range(count)]


def render_folding(motion: FoldingMotion, frame_dir=None, gif_path=None, size=(480, 360), azimuth: float = 35.0,
                   elevation: float = 25.0, duration_ms: int = 80) -> list:
    """Render every frame of a motion (one colour per strip); write PNGs and/or an animated GIF.

    Parameters
    ----------
    motion : FoldingMotion
    frame_dir : str or Path, optional
        Directory for ``frame_000.png`` ...; created if missing.
    gif_path : str or Path, optional
        Animated GIF (pillow), looping, there and back.
    size, azimuth, elevation
        See :func:`ctubes.viz.render.render_tube`.
    duration_ms : int
        Time per GIF frame.

    Returns
    -------
    list of PIL.Image.Image
    """
    images = []
    for k, fr in enumerate(motion.frames):
        centre = fr.mean(axis=1)
        tube = Tube(directrix=centre, vertices=fr, plane_normals=np.zeros_like(centre), apex=np.ones(len(fr)),
                    closed_generatrix=motion.closed_generatrix)
        img = render_tube(tube, None, size=size, azimuth=azimuth, elevation=elevation)
        images.append(img)
        if frame_dir is not None:
            Path(frame_dir).mkdir(parents=True, exist_ok=True)
            buf = io.BytesIO()
            img.save(buf, format="PNG", optimize=True)
            atomic_write_bytes(Path(frame_dir) / f"frame_{k:03d}.png", buf.getvalue())
    if gif_path is not None:
        seq = [im.convert("P", palette=Image.Palette.ADAPTIVE, colors=255) for im in images + images[-2:0:-1]]
        buf = io.BytesIO()
        seq[0].save(buf, format="GIF", save_all=True, append_images=seq[1:], duration=duration_ms, loop=0)
        atomic_write_bytes(gif_path, buf.getvalue())
    return images


def fold_lobes(tube, count: int, fold_parameters=None, *, closed_generatrix: bool | None = None,
               **options) -> list[FoldingMotion]:
    """Fold each of ``count`` congruent lobes of a tube independently (Fig. 19, right).

    Parameters
    ----------
    tube : Tube or (M, N, 3) float array
        ``M - 1`` divisible by ``count``.
    count : int
    fold_parameters : (F,) float array, optional
        See :func:`folding_motion`.
    closed_generatrix : bool, optional
        Required for array input.
    **options
        Passed to :func:`folding_motion`.

    Returns
    -------
    list of FoldingMotion, one per lobe.
    """
    if hasattr(tube, "vertices"):
        V, closed = np.asarray(tube.vertices, dtype=float), tube.closed_generatrix
        closed = closed if closed_generatrix is None else bool(closed_generatrix)
    else:
        V = np.asarray(tube, dtype=float)
        if closed_generatrix is None:
            raise InvalidInputError("closed_generatrix: required when the tube is given as an (M, N, 3) array")
        closed = bool(closed_generatrix)
    return [folding_motion(lobe, fold_parameters, closed_generatrix=closed, **options)
            for lobe in split_lobes(V, count)]


def folding_summary(motions) -> dict:
    """Numbers of one or several motions for reports: rigidity, planarity, flatness, self-intersections.

    Returns
    -------
    dict
        ``complete``, ``frames``, ``max_rigidity_error``, ``max_face_nonplanarity``,
        ``final_flatness`` (largest over the motions) and ``self_intersecting_frames``
        (frames with intersecting non-adjacent quads, summed over the motions).
    """
    motions = [motions] if isinstance(motions, FoldingMotion) else list(motions)
    return {
        "complete": all(m.complete for m in motions),
        "frames": int(sum(len(m.frames) for m in motions)),
        "max_rigidity_error": float(max(m.constraint_error.max() for m in motions)),
        "max_face_nonplanarity": float(max(max_face_nonplanarity(m) for m in motions)),
        "final_flatness": float(max(flatness(m.frames[-1]) for m in motions)),
        "self_intersecting_frames": int(sum(sum(n > 0 for n in motion_self_intersections(m)) for m in motions)),
    }
