"""Fig. 21 tube network: both stages, printed as rows shaped like Table 1 ("21 (center)", "21 (right)").

    python benchmarks/bench_network.py [--max-iterations N] [--json FILE] [--design PATH]

Columns: row, iterations (* = the stage's maximum was reached), K and M as "tubes x per tube", wall time
of the stage (mm:ss, compilation included), compilation time, mean value-and-gradient time, number of
free variables, variables, terms (equation numbers; "E" = end match, "A" = arm tangency), and the
largest joint mismatch in mm at the design's physical size after the stage. Paper (Apple M1, 8 cores):
21 (center) 1000* iterations 01:36, 21 (right) 5000* iterations 05:25. Numbers taken on a loaded
machine are inflated; run twice to see warm-cache compile times.
"""

from __future__ import annotations

import argparse
import json
import sys

from ctubes.design.network import fig21_spec, load_network_design
from ctubes.io.atomic import atomic_write_text
from ctubes.network import initial_state, joint_mismatch, network_tubes
from ctubes.network.solver import optimize_network

SHORT = {"control_points": "Q", "plane_normals": "P", "positions": "Y", "rotations": "Y_rot"}
EQ = {"target_fit": "5", "end_match": "E", "gluing_edges": "8", "normal_smoothness": "10", "arm_tangency": "A"}
PAPER = {0: ("21 (center)", "1000*", "01:36"), 1: ("21 (right)", "5000*", "05:25")}


def _mmss(seconds: float) -> str:
    return f"{int(seconds // 60):02d}:{seconds % 60:04.1f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-iterations", type=int, default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--design", default=None, help="a network design file (default: the Fig. 21 one)")
    args = ap.parse_args(argv)
    spec = fig21_spec() if args.design is None else load_network_design(args.design)
    spec = spec.with_max_iterations(args.max_iterations)
    state = initial_state(spec)
    start = max(j["mismatch_mm"] for j in joint_mismatch(spec, state))
    print(f"{spec.name}: {spec.num_tubes} tubes, {spec.num_connectors} connectors, N={spec.connector.N}, "
          f"unit {spec.unit_mm} mm; initial max joint mismatch {start:.3f} mm")
    header = (f"{'row':<12} {'iters':>6} {'K':>7} {'M':>8} {'time':>8} {'compile':>8} {'ms/eval':>8} {'vars':>5}  "
              f"{'variables':<12} {'terms':<12} {'mismatch mm':>11}  paper")
    print(header)
    print("-" * len(header))
    rows = []
    for k, stage in enumerate(spec.stages):
        res = optimize_network(spec, stage, state, progress=False)
        state = res.state
        mismatch = max(j["mismatch_mm"] for j in joint_mismatch(spec, state))
        w = stage.weights()
        terms = ", ".join(EQ[n] for n in EQ if w.get(n, 0) > 0 and n != "gluing_edges")
        star = "*" if res.iterations >= stage.max_iterations else ""
        label, p_iter, p_time = PAPER.get(k, (stage.name, "", ""))
        row = {"row": label, "stage": stage.name, "iterations": res.iterations, "max_reached": bool(star),
               "evaluations": res.evaluations, "K": f"{spec.num_tubes}x{spec.K}", "M": f"{spec.num_tubes}x{spec.M}",
               "time_s": res.time_s, "compile_s": res.compile_s, "eval_ms": res.eval_ms,
               "num_variables": res.num_variables, "variables": [SHORT[v] for v in stage.variables],
               "terms": res.terms, "status": res.status, "max_mismatch_mm": mismatch,
               "paper": {"iterations": p_iter, "time": p_time}}
        rows.append(row)
        print(f"{label:<12} {str(res.iterations) + star:>6} {row['K']:>7} {row['M']:>8} {_mmss(res.time_s):>8} "
              f"{res.compile_s:>7.1f}s {res.eval_ms:>8.2f} {res.num_variables:>5}  "
              f"{', '.join(row['variables']):<12} {terms:<12} {mismatch:>11.2e}  {p_iter} {p_time}")
        sys.stdout.flush()
    planar = max(t.metrics()["max_quad_nonplanarity"] for t in network_tubes(spec, state))
    print(f"max quad non-planarity {planar:.1e}; (measured under shared load)")
    if args.json:
        atomic_write_text(args.json, json.dumps({"rows": rows, "initial_max_mismatch_mm": start,
                                                 "max_quad_nonplanarity": planar}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
