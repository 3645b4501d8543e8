"""The rest-of-paper features of a design: the tube a run exports, and the extra outputs written after it.

``main_tube`` is the tube the usual outputs describe: the optimized C-tube, a double
cone-net (``[cone_net]``, Appendix D) or a tube with a line-network generatrix
(``generatrix.kind = "line_network"``, Fig. 20). ``write_features`` adds the outputs of
``[folding]`` (Fig. 19), ``[smooth]`` (Appendix B), ``[second_directrix]`` (Appendix C)
and the network's own files, and returns what goes into ``result.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ctubes.core.construction import construct
from ctubes.core.generatrix import place_generatrix
from ctubes.core.intersections import self_intersections
from ctubes.core.tube import Tube
from ctubes.design.build import network_generatrix
from ctubes.design.features import is_line_network
from ctubes.io.atomic import atomic_write_text
from ctubes.io.mesh import format_float
from ctubes.variants.conenets import (
    conical_plane_normals,
    double_cone_net,
    node_axes,
    ruling_concurrency,
    second_directrix,
    support_apex_residual,
    torsion_residual,
)
from ctubes.variants.folding import FoldingMotion, fold_lobes, folding_summary, render_folding
from ctubes.variants.line_network import build_network_tube, unroll_network
from ctubes.variants.smooth import discrete_inputs, discrete_tube, solve_smooth_ctube, spline_curve

__all__ = ["main_tube", "network_metrics", "write_features"]


def main_tube(design, params):
    """The tube the run's usual outputs describe (``tube.obj``, renders, metrics, fabrication).

    Returns
    -------
    ctubes.Tube or ctubes.variants.line_network.NetworkTube

    Examples
    --------
    >>> from ctubes.design import load_design, tube_params
    >>> beam = load_design("fig20-hollow-beam")
    >>> net = main_tube(beam, tube_params(beam))
    >>> net.num_strips, int(net.degrees().max())
    (12, 3)
    """
    doc = design.doc
    if is_line_network(design):

        profile, edges = network_generatrix(design)
        return build_network_tube(params.directrix(), profile, edges, params.plane_normals, params.apex,
                                  theta=params.theta, scale=params.scale)
    if doc.get("cone_net") is not None:

        c = doc["cone_net"]
        X = params.directrix()
        V = double_cone_net(X, c["apices"], c["lengths"], params.apex)
        P = conical_plane_normals(X, c["apices"])
        apex = np.ones(len(X)) if params.apex is None else np.asarray(params.apex, dtype=float)
        return Tube(directrix=X, vertices=V, plane_normals=P, apex=apex,
                    closed_generatrix=bool(doc["generatrix"]["closed"]))
    return params.tube()


def network_metrics(tube) -> dict:
    """result.json metrics of a line-network tube (no closure: the graph has no cyclic order)."""
    m = tube.metrics()
    X = tube.directrix
    closed = bool(np.allclose(X[0], X[-1]))
    lengths = np.linalg.norm(np.diff(tube.vertices, axis=0), axis=-1)
    return {
        "max_quad_nonplanarity": float(m["max_quad_nonplanarity"]),
        "min_gluing_edge_length": float(lengths.min()),
        "strips": int(m["strips"]),
        "M": int(m["M"]),
        "N": int(m["N"]),
        "closure_error": float(np.abs(tube.vertices[-1] - tube.vertices[0]).max()) if closed else None,
        "defect_angle_deg": None,
        "self_intersections": _self_intersections(tube),
        "max_strips_per_gluing_curve": int(m["max_strips_per_gluing_curve"]),
    }


def _v(p) -> str:
    return "v " + " ".join(format_float(c) for c in p)


def _self_intersections(tube) -> int:
    return len(self_intersections(tube))


def write_features(design, params, tube, out_dir: Path, files: dict, notes: list, log) -> dict:
    """Write every feature output of the design; return the entries they add to ``result.json``."""
    doc = design.doc
    extra: dict = {}
    if is_line_network(design):
        extra["network"] = _write_network(tube, out_dir, files)
    if doc.get("cone_net") is not None:

        conc = ruling_concurrency(tube.vertices, tube.closed_generatrix)
        extra["cone_net"] = {
            "ruling_concurrency": float(np.max(conc)),
            "support_apex_residual": float(np.max(support_apex_residual(tube.vertices, tube.directrix,
                                                                        doc["cone_net"]["apices"]))),
        }
    if doc.get("smooth") is not None:
        extra["smooth"] = _write_smooth(design, params, out_dir, files)
    if doc.get("second_directrix") is not None:
        extra["second_directrix"] = _write_second_directrix(design, tube, out_dir, files)
    if doc.get("folding") is not None:
        extra["folding"] = _write_folding(design, tube, out_dir, files)
    return extra


def _write_network(tube, out_dir: Path, files: dict) -> dict:

    flat = unroll_network(tube)
    if files.get("obj") != "strips_flat.obj":  # else ctubes.fabrication wrote it, with the same groups and faces
        _write_flat_network(flat, out_dir, files)
    # a flat strip keeps its lengths: the largest change of a ruling's length is the unrolling's isometry error
    err = max(float(np.abs(np.linalg.norm(f[:, 1] - f[:, 0], axis=-1)
                           - np.linalg.norm(s[:, 1] - s[:, 0], axis=-1)).max())
              for f, s in zip(flat, tube.strips(), strict=True))
    return {"edges": tube.edges.tolist(), "max_strips_per_gluing_curve": int(tube.degrees().max()),
            "unroll_ruling_length_error": err}


def _write_flat_network(flat, out_dir: Path, files: dict) -> None:
    lines = ["# ctubes unrolled line-network strips: one group per strip, in the plane z = 0"]
    count = 0
    for s, rulings in enumerate(flat):
        M = len(rulings)
        lines += [_v((*p, 0.0)) for p in rulings.reshape(-1, 2)]
        lines.append(f"g strip_{s}")
        # ruling j is points (2 j, 2 j + 1); the quad between rulings j and j + 1
        lines += [f"f {count + 2 * j + 1} {count + 2 * j + 3} {count + 2 * j + 4} {count + 2 * j + 2}"
                  for j in range(M - 1)]
        count += 2 * M
    atomic_write_text(out_dir / "strips_flat.obj", "\n".join(lines) + "\n")
    files["strips_flat"] = "strips_flat.obj"


def _write_smooth(design, params, out_dir: Path, files: dict) -> dict:

    s = design.doc["smooth"]
    curve = spline_curve(params.control_points, params.closed)
    M = s["M"] or params.M
    t = np.linspace(0.0, 1.0, M)
    apex = float(design.doc["tube"]["apex"])
    X, P, _ = discrete_inputs(curve, t, None, apex)
    # the first cross-section in the exact normal plane at t = 0, which the smooth tube needs
    G0 = place_generatrix(X, params.profile, theta=params.theta, scale=params.scale, plane_normals=P)
    sol = solve_smooth_ctube(curve, G0, np.linspace(0.0, 1.0, s["samples"]), None, apex, rtol=s["rtol"],
                             atol=s["atol"])
    disc = discrete_tube(curve, G0, M, None, apex, rtol=s["rtol"], atol=s["atol"])
    # halving the step (2 M - 1 vertices share the M ones) gives the observed order of convergence
    finer = discrete_tube(curve, G0, 2 * M - 1, None, apex, rtol=s["rtol"], atol=s["atol"])
    order = float(np.log2(disc.meta["smooth_deviation"] / finer.meta["smooth_deviation"]))
    _write_curves_obj(out_dir / "smooth.obj", sol.vertices, curve[0](np.linspace(0.0, 1.0, s["samples"])),
                      "smooth C-tube (Appendix B): gluing curves as polylines")
    files["smooth"] = "smooth.obj"
    V = sol.vertices
    return {"samples": int(s["samples"]), "M": int(M), "rtol": s["rtol"], "atol": s["atol"], "apex": apex,
            "smooth_deviation": float(disc.meta["smooth_deviation"]),
            "smooth_deviation_2M": float(finer.meta["smooth_deviation"]), "observed_order": order,
            "nfev": int(sol.nfev),
            "discrete_max_quad_nonplanarity": float(disc.metrics()["max_quad_nonplanarity"]),
            "open_end_gap": float(np.linalg.norm(V[-1] - V[0], axis=-1).max()) if params.closed else None}


def _write_curves_obj(path, vertices, directrix, comment: str) -> None:
    V = np.asarray(vertices, dtype=float)
    T, N, _ = V.shape
    lines = [f"# ctubes {comment}"]
    lines += [_v(p) for p in V.transpose(1, 0, 2).reshape(-1, 3)]
    for i in range(N):
        lines.append(f"g gluing_curve_{i}")
        lines.append("l " + " ".join(str(i * T + k + 1) for k in range(T)))
    base = N * T
    lines += [_v(p) for p in np.asarray(directrix, dtype=float)]
    lines += ["g directrix", "l " + " ".join(str(base + k + 1) for k in range(len(directrix)))]
    atomic_write_text(path, "\n".join(lines) + "\n")


def _write_second_directrix(design, tube, out_dir: Path, files: dict) -> dict:

    X = tube.directrix
    Y, P, b = second_directrix(tube.vertices, X, tube.apex, tube.plane_normals,
                               X[0] + np.asarray(design.doc["second_directrix"]["offset"], dtype=float))
    rebuilt = construct(Y, tube.vertices[0], P, b)
    axes = node_axes(tube.vertices, Y)
    M, N = tube.vertices.shape[:2]
    lines = ["# ctubes second support structure (Appendix C): node axes from the second directrix"]
    lines += [_v(p) for p in axes.reshape(-1, 3)]
    lines.append("g node_axes")
    lines += [f"l {2 * k + 1} {2 * k + 2}" for k in range(M * N)]
    base = 2 * M * N
    lines += [_v(p) for p in Y]
    lines += ["g second_directrix", "l " + " ".join(str(base + k + 1) for k in range(M))]
    atomic_write_text(out_dir / "supports_second.obj", "\n".join(lines) + "\n")
    files["supports_second"] = "supports_second.obj"
    return {"torsion_residual": torsion_residual(tube.vertices, Y),
            "torsion_residual_first": torsion_residual(tube.vertices, X),
            "tube_unchanged": float(np.abs(rebuilt - tube.vertices).max()),
            "mean_distance": float(np.linalg.norm(Y - X, axis=-1).mean()),
            "apex_range": [float(b.min()), float(b.max())]}


def _write_folding(design, tube, out_dir: Path, files: dict) -> dict:

    f = design.doc["folding"]
    motions = fold_lobes(tube, f["lobes"], np.linspace(1.0, f["end"], f["steps"]))
    summary = folding_summary(motions)
    first = motions[0]
    F = len(first.frames)
    keep = sorted({int(round(k)) for k in np.linspace(0, F - 1, f["frames"])}) if f["frames"] else []
    gif = out_dir / "folding.gif" if f["gif"] else None
    if keep:
        picked = FoldingMotion(frames=first.frames[keep], fold=first.fold[keep],
                               constraint_error=first.constraint_error[keep],
                               newton_iterations=first.newton_iterations[keep],
                               closed_generatrix=first.closed_generatrix)
        render_folding(picked, out_dir / "folding", None, size=tuple(f["size"]))
        files["folding_frames"] = "folding/"
    if gif is not None:
        render_folding(first, None, gif, size=tuple(f["size"]))
        files["folding_gif"] = "folding.gif"
    return {**summary, "lobes": int(f["lobes"]), "fold_end": [float(m.fold[-1]) for m in motions],
            "messages": [m.message for m in motions if m.message]}
