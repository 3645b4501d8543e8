"""Reproduce the designs of Table 1 that need no outside data, and print a table shaped like it.

The designs are TOML files in ``benchmarks/table1/``, read through :func:`ctubes.design.load_design` like any
other design (they differ from the gallery's Fig. 9-12 examples in their weights and, for Fig. 10-12, their
curves: they are the rows this benchmark has always measured).

    python benchmarks/table1.py [--json FILE] [--only fig9] [--max-iterations N] [--no-gallery]

Each row: design, iterations, the reference implementation's iterations on the same design (issue 17, measured
with the authors' code on this machine; "*" marks its cap), the paper's Table 1 iterations, evaluations, K, M,
N, variables, terms (equation numbers), wall time of the whole optimization (compilation included), compile
time, mean value-and-gradient time, final objective, closure error, defect angle, and the acceptance checks of
issue 3. After the benchmark's own designs come the gallery designs issue 17 compared (Fig. 14, 15, 16, 19) and
Fig. 11's gallery variant, as shipped. Numbers taken on a loaded machine are inflated; re-run to compare. Run
twice to see warm-cache times.

Iteration counts of the non-convex rows (Fig. 9 (2), Fig. 10) are chaotic: a change of the start in the 12th
digit moves them by a factor of 2 or more (issue 17), so compare medians over repeated changes, not one run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ctubes.core.generatrix import regular_polygon
from ctubes.core.metrics import closure_error as _closure_error
from ctubes.core.metrics import closure_report, max_quad_nonplanarity, signed_gluing_edge_lengths
from ctubes.core.mtube import defect_angle
from ctubes.core.torus_knot import closing_minor_radius, torus_knot_directrix
from ctubes.core.tube import build_tube
from ctubes.design import load_design, stages, symmetry, tube_params
from ctubes.io.atomic import atomic_write_text
from ctubes.optimize import TERMS, Symmetry, run_stages
from ctubes.optimize.terms import cross_section_diameters

#: The benchmark's designs, in the order of Table 1: design files in benchmarks/table1/, and the row whose final
#: variables start each (Fig. 9 (4) starts from (3)). Weights are ours (the paper does not list them).
DESIGNS_DIR = Path(__file__).resolve().parent / "table1"
ROWS = (("fig9-1", None), ("fig9-2", None), ("fig9-3", None), ("fig9-4", "fig9-3"), ("fig10-planar", None),
        ("fig10-nonplanar", None), ("fig11", None), ("fig12-r0.2", None), ("fig12-r0.205", None),
        ("fig12-r0.25", None))
#: Gallery designs (ctubes/examples) issue 17 compared with the reference, run as shipped after the rows above
#: (and Fig. 11's gallery variant, whose objective block scaling moved to another local minimum).
GALLERY = ("fig11-scaling", "fig14-klein-bottle", "fig15-rocking-chair", "fig16-bridge-repulsion",
           "fig16-bridge-tangency", "fig19-accordion")
#: Iterations of the reference implementation on each design (issue 17's table; "*": stopped at its cap).
REFERENCE_ITERATIONS = {
    "fig9-1": "13", "fig9-2": "290", "fig9-3": "214", "fig9-4": "1000*", "fig10-planar": "783",
    "fig10-nonplanar": "963", "fig11": "397", "fig12-r0.205": "1427", "fig14-klein-bottle": "1000*",
    "fig15-rocking-chair": "1000*", "fig16-bridge-repulsion": "28", "fig16-bridge-tangency": "134",
    "fig19-accordion": "3",
}
#: Iterations the paper's Table 1 lists for the same figures ("*": its cap). Its designs' weights are not
#: published, so these compare orders of magnitude, not counts: Fig. 10 (center) is the planar row, (right) the
#: non-planar one; Fig. 12's rows are not matched to its top and bottom results.
PAPER_ITERATIONS = {
    "fig9-1": "9", "fig9-2": "47", "fig9-3": "203", "fig9-4": "1000*", "fig10-planar": "1459",
    "fig10-nonplanar": "1254", "fig11": "416", "fig14-klein-bottle": "829", "fig15-rocking-chair": "1000*",
    "fig16-bridge-repulsion": "82", "fig16-bridge-tangency": "158", "fig19-accordion": "69",
}


@dataclass(frozen=True)
class Row:
    """One row of the benchmark: the loaded design, what it starts from, and the facts its checks need."""

    design: object
    start_from: str | None
    shift: int | None
    notes: dict

    @property
    def name(self) -> str:
        return self.design.name


def gluing_ratio(tube) -> np.ndarray:
    """Signed gluing-edge lengths of eq. (8) over the directrix edge lengths, ``(M - 1, N)``."""
    lengths = np.asarray(signed_gluing_edge_lengths(tube.vertices, tube.directrix))
    edges = np.linalg.norm(np.diff(tube.directrix, axis=0), axis=1)
    return lengths / edges[:, None]


def fig11_scaling(M: int) -> np.ndarray:
    """Fig. 11's cross-section scale along the tube: 1 at the ends, 1.6 in the middle."""
    t = np.linspace(0.0, 1.0, M)
    return 1.0 + 0.6 * np.sin(np.pi * t) ** 2


def closure_error(tube, shift: int | None) -> float:
    """Largest end-to-start vertex distance over the generatrix diagonal, prescribed or best shift."""
    if shift is None:
        return closure_report(tube.vertices)["closure_error"]
    return _closure_error(tube.vertices, shift)


def _term_args(design, name: str) -> dict | None:
    return next((dict(t.args) for s in design.stages for t in s.terms if t.name == name), None)


def make_row(name: str, start_from: str | None, max_iterations: int | None = None) -> Row:
    """Load ``benchmarks/table1/<name>.toml`` (or the gallery design ``name``) and derive the closure shift and
    the notes of its checks.

    The closure shift is the one the design prescribes: ``closure_exact``'s ``shift``, or for a lobe
    matched by ``end_match`` under an n-fold rotation, n times the lobe's shift.
    """
    source = name if name in GALLERY else DESIGNS_DIR / f"{name}.toml"
    design = load_design(source, max_iterations=max_iterations)
    mtube = tube_params(design).tube()
    exact, lobe = _term_args(design, "closure_exact"), _term_args(design, "end_match")
    shift, notes = (exact or {}).get("shift"), {}
    if name.startswith("fig10"):
        notes["mtube_negative_gluing_edges"] = int((gluing_ratio(mtube) < 0).sum())
    elif name == "fig11":
        X = mtube.directrix
        naive = X[:, None, :] + fig11_scaling(mtube.M)[:, None, None] * (mtube.vertices - X[:, None, :])
        notes["naive_max_quad_nonplanarity"] = max_quad_nonplanarity(naive, True)
    elif name.startswith("fig12"):
        notes["lobe_shift"] = int(lobe["shift"])
        notes["mtube_closure_error"] = closure_report(mtube.vertices)["closure_error"]
        shift = (symmetry(design).order * notes["lobe_shift"]) % mtube.N
    return Row(design, start_from, shift, notes)


def all_rows(max_iterations: int | None = None, gallery: bool = True) -> list[Row]:
    """Every row of the benchmark, in the order of Table 1, then (``gallery``) the gallery designs of issue 17."""
    rows = ROWS + tuple((name, None) for name in GALLERY) if gallery else ROWS
    return [make_row(name, start, max_iterations) for name, start in rows]


SHORT = {"control_points": "Q", "plane_normals": "P", "apex": "a", "theta": "theta", "scale": "scale"}


def _equation(name: str) -> str:
    eq = TERMS[name].equation
    return eq.replace("eq. (", "").split(")")[0] if eq.startswith("eq. (") else name


def _defect_deg(directrix, reference_deg: float) -> float:
    """Defect angle in degrees, unwrapped to within 180 of the reference (so 0 near 232.6 reads 360)."""
    phi = np.degrees(defect_angle(directrix))
    return float(phi + 360.0 * np.round((reference_deg - phi) / 360.0))


def run_design(row: Row, results: dict) -> dict:
    initial = tube_params(row.design)
    params = results[row.start_from].params if row.start_from else initial
    initial_tube = initial.tube()
    design_stages = stages(row.design)
    t0 = time.perf_counter()
    stage_results = run_stages(params, design_stages, progress=False)
    wall = time.perf_counter() - t0
    final = stage_results[-1]
    results[row.name] = final
    tube = final.params.tube()
    stage = design_stages[-1]
    names = sorted({t.name for s in design_stages for t in s.all_terms()} - {"gluing_edges", "unit_normals"})
    out = {
        "design": row.name,
        "iterations": sum(r.iterations for r in stage_results),
        "reference_iterations": REFERENCE_ITERATIONS.get(row.name),
        "paper_iterations": PAPER_ITERATIONS.get(row.name),
        "evaluations": sum(r.evaluations for r in stage_results),
        "K": final.params.K, "M": final.params.M, "N": final.params.N,
        "variables": ", ".join(SHORT[v] for v in stage.variables),
        "terms": ", ".join(sorted({_equation(n) for n in names}, key=lambda s: (len(s), s))),
        "time_s": wall,
        "compile_s": sum(r.compile_s for r in stage_results),
        "solve_s": sum(r.solve_s for r in stage_results),
        "eval_ms": float(np.mean([r.eval_ms for r in stage_results])),
        "objective": final.objective,
        "status": final.status,
        "closure_error": None,
        "defect_angle_deg": None,
        "max_quad_nonplanarity": max_quad_nonplanarity(tube.vertices, tube.closed_generatrix),
        "final_terms": final.terms,
    }
    if final.params.closed:
        out["closure_error"] = closure_error(tube, row.shift)
        ref = np.degrees(defect_angle(initial_tube.directrix))
        out["defect_angle_deg"] = _defect_deg(tube.directrix, ref)
        out["initial_defect_angle_deg"] = float(ref)
    out["checks"] = _checks(row, out, tube, initial_tube, final)
    return out


def _checks(row: Row, out: dict, tube, initial_tube, final) -> dict:
    """The acceptance checks of issue 3 for one row; adds the measured quantities they compare to ``out``."""
    checks = {}
    name = row.name
    if name == "fig9-1":
        checks["defect 240 +-0.1"] = abs(out["defect_angle_deg"] - 240.0) <= 0.1
        checks["closure_error <= 1e-4"] = out["closure_error"] <= 1e-4
    elif name == "fig9-2":
        checks["defect 360 +-0.1"] = abs(out["defect_angle_deg"] - 360.0) <= 0.1
        checks["closure_error <= 1e-5"] = out["closure_error"] <= 1e-5
    elif name == "fig9-3":
        checks["directrix unchanged"] = bool(np.array_equal(tube.directrix, initial_tube.directrix))
        checks["closure_error <= 1e-4"] = out["closure_error"] <= 1e-4
    elif name == "fig9-4":
        d = cross_section_diameters(tube.vertices, tube.directrix, True)
        target = cross_section_diameters(initial_tube.vertices, initial_tube.directrix, True)[0]
        out["max_diameter_deviation"] = float(np.abs(d / target - 1).max())
        checks["diameters within 2%"] = out["max_diameter_deviation"] <= 0.02
        checks["closure_error <= 1e-3"] = out["closure_error"] <= 1e-3
    elif name.startswith("fig10"):
        ratio = gluing_ratio(tube)
        out["initial_negative_gluing_edges"] = row.notes["mtube_negative_gluing_edges"]
        out["min_gluing_ratio"] = float(ratio.min())
        out["R"] = final.terms["gluing_edges"]
        checks["M-tube folds over"] = row.notes["mtube_negative_gluing_edges"] > 0
        checks["R = 0"] = final.terms["gluing_edges"] == 0.0
    elif name == "fig11":
        s = fig11_scaling(tube.M)
        d = cross_section_diameters(tube.vertices, tube.directrix, False)
        d0 = cross_section_diameters(initial_tube.vertices, initial_tube.directrix, False)
        out["naive_max_quad_nonplanarity"] = row.notes["naive_max_quad_nonplanarity"]
        out["max_diameter_deviation"] = float(np.abs(d / (s * d0) - 1).max())
        checks["naive scaling non-planar (> 1e-4)"] = row.notes["naive_max_quad_nonplanarity"] > 1e-4
        checks["planarity <= 1e-10"] = out["max_quad_nonplanarity"] <= 1e-10
        checks["scaled diameters within 2%"] = out["max_diameter_deviation"] <= 0.02
    elif name.startswith("fig12"):
        sym = Symmetry("rotation", 7)
        Mp, k = (tube.M - 1) // 7, row.notes["lobe_shift"]
        V = tube.vertices
        err = max(np.linalg.norm(np.roll(sym.transform_points(V[j]), -k, axis=0) - V[j + Mp], axis=1).max()
                  for j in range(tube.M - Mp))
        D = np.linalg.norm(np.ptp(V[0], axis=0))
        out["lobe_congruence_error"] = float(err / D)
        out["mtube_closure_error"] = row.notes["mtube_closure_error"]
        out["lobe_turn_deg"] = 90.0 * k
        checks["closure_error <= 1e-4"] = out["closure_error"] <= 1e-4
        checks["lobes congruent <= 1e-4"] = out["lobe_congruence_error"] <= 1e-4
    return checks


def warm_up_jax() -> float:
    """Pay JAX's one-time start-up (backend, tracing and lowering machinery) on a tiny scan, outside the timings.

    Like ``import``, this is a cost per process, not per design; ``--no-warmup`` leaves it in the first row.
    """
    import jax
    import jax.numpy as jnp

    t0 = time.perf_counter()

    def f(x):
        return jax.lax.scan(lambda c, y: (c * y + jnp.sin(c), c), x, jnp.arange(3.0))[0].sum()

    jax.jit(jax.value_and_grad(f))(jnp.ones(2))[1].block_until_ready()
    return time.perf_counter() - t0


def bisection_row() -> dict:
    t0 = time.perf_counter()
    r, steps = closing_minor_radius()
    elapsed = time.perf_counter() - t0
    report = closure_report(build_tube(torus_knot_directrix(r), regular_polygon(4, 0.06)).vertices)
    return {"design": "fig12-mtube-bisection", "minor_radius": r, "bisection_steps": steps, "time_s": elapsed,
            "mtube_closure_error": report["closure_error"]}


def _fmt(v, spec):
    return "-" if v is None else format(v, spec)


def print_table(rows, stream=sys.stdout):
    head = (f"{'design':22s} {'iters':>6s} {'ref':>6s} {'paper':>6s} {'evals':>6s} {'K':>4s} {'M':>4s} {'N':>2s} "
            f"{'vars':>6s} {'terms':>10s} {'time s':>7s} {'comp s':>7s} {'eval ms':>7s} {'objective':>10s} "
            f"{'closure':>9s} {'defect':>8s}  checks")
    print(head, file=stream)
    print("-" * len(head), file=stream)
    for r in rows:
        if "iterations" not in r:
            print(f"{r['design']:22s} minor radius {r['minor_radius']:.6f} after {r['bisection_steps']} bisection "
                  f"steps ({r['time_s']:.2f} s); M-tube closure error there {r['mtube_closure_error']:.2e}",
                  file=stream)
            continue
        checks = " ".join(("ok " if v else "FAIL ") + k for k, v in r["checks"].items())
        print(f"{r['design']:22s} {r['iterations']:6d} {r.get('reference_iterations') or '-':>6s} "
              f"{r.get('paper_iterations') or '-':>6s} "
              f"{r['evaluations']:6d} {r['K']:4d} {r['M']:4d} {r['N']:2d} "
              f"{r['variables']:>6s} {r['terms']:>10s} {r['time_s']:7.2f} {r['compile_s']:7.2f} {r['eval_ms']:7.3f} "
              f"{r['objective']:10.3e} {_fmt(r['closure_error'], '9.2e')} {_fmt(r['defect_angle_deg'], '8.2f')}  "
              f"{checks}", file=stream)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the rows as JSON to this file")
    ap.add_argument("--only", nargs="*", help="design name prefixes to run (e.g. fig9 fig12-r0.2)")
    ap.add_argument("--max-iterations", type=int, default=None, help="cap every stage (quick runs)")
    ap.add_argument("--no-warmup", action="store_true", help="leave JAX's per-process start-up in the first design")
    ap.add_argument("--no-gallery", action="store_true", help="only the benchmark's own designs (no Fig. 14-19)")
    args = ap.parse_args(argv)
    if not args.no_warmup:
        print(f"JAX start-up (not in the timings): {warm_up_jax():.2f} s", file=sys.stderr)
    designs = all_rows(args.max_iterations, gallery=not args.no_gallery)
    wanted = set()
    if args.only:
        for d in designs:
            if any(d.name.startswith(p) for p in args.only):
                wanted.add(d.name)
                if d.start_from:
                    wanted.add(d.start_from)
    rows, results = [], {}
    t0 = time.perf_counter()
    for d in designs:
        if args.only and d.name not in wanted:
            continue
        rows.append(run_design(d, results))
        print(f"... {d.name}: {rows[-1]['time_s']:.2f} s", file=sys.stderr, flush=True)
    if not args.only or any("fig12".startswith(p) or p.startswith("fig12") for p in args.only):
        rows.append(bisection_row())
    total = time.perf_counter() - t0
    print_table(rows)
    fig9 = [r for r in rows if r["design"].startswith("fig9")]
    if len(fig9) == 4:
        print(f"\nFig. 9 (1)-(4) together: {sum(r['time_s'] for r in fig9):.2f} s (measured under shared load)")
    print(f"all: {total:.2f} s")
    if args.json:
        atomic_write_text(args.json, json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
