"""Run every built-in design at full size and print a table shaped like the paper's Table 1.

    python benchmarks/gallery.py                      # all designs, in this process
    python benchmarks/gallery.py trefoil-lamp fig12-ctube --json out.json
    python benchmarks/gallery.py --cold trefoil-lamp  # `ctubes run` in a fresh process with an empty JIT cache

Columns: design, figure, iterations (all stages) beside the paper's (Table 1), K, M, N, optimization time
(compile included) beside the paper's (seconds, PyTorch on an 8-core M1), whole run time (outputs included),
variables, terms, final objective, closure error, defect angle, self-intersecting quads, segments, sheets.
Times depend on the machine's load; re-run rather than compare across machines.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The paper's Table 1 (iterations, optimization time in seconds on an 8-core M1, PyTorch) for the designs that
#: reproduce one of its rows; "*" marks a row that stopped at its iteration cap. fig12-ctube (r = 0.25) is the
#: bottom row of Fig. 12 (fig12-rmf is the RMF tube, not optimized); Fig. 17 is its top-right row; Fig. 21 sums
#: its two stages.
PAPER = {
    "knotted-lamp": ("2000*", 88), "fig9-1-chamfer-closure": ("9", 1), "fig9-2-integer-closure": ("47", 5),
    "fig9-3-plane-normals": ("203", 14), "fig9-4-normals-apex": ("1000*", 78), "fig10-planar": ("1459", 37),
    "fig10-nonplanar": ("1254", 29), "fig11-scaling": ("416", 17), "fig12-ctube": ("764", 124),
    "fig14-klein-bottle": ("829", 18), "fig15-rocking-chair": ("1000*", 159),
    "fig16-bridge-repulsion": ("82", 10), "fig16-bridge-tangency": ("158", 23), "fig17-minimal-surface": ("200*", 12),
    "fig19-accordion": ("69", 23), "fig21-network": ("6000*", 421),
}


def _is_network(name: str) -> bool:
    try:
        from ctubes.design.network import is_network_design
    except ImportError:
        return False
    return is_network_design(name)


def run_in_process(name: str, out_root: Path) -> dict:
    from ctubes.design import load_design
    from ctubes.runs.pipeline import run_design

    t0 = time.perf_counter()
    if _is_network(name):  # Fig. 21: its own loader and pipeline
        from ctubes.runs.network import run_network_design
        outcome = run_network_design(name, out_root / name, quiet=True)
        return row(name, None, outcome.result, time.perf_counter() - t0, outcome.status)
    design = load_design(name)
    outcome = run_design(design, out_root / name, quiet=True)
    wall = time.perf_counter() - t0
    return row(name, design, outcome.result, wall, outcome.status)


def run_cold(name: str, out_root: Path) -> dict:
    from ctubes.design import load_design

    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "CTUBES_CACHE_DIR": cache}
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "ctubes", "run", name, "--out", str(out_root / name), "--quiet"],
                              env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    result = json.loads((out_root / name / "result.json").read_text()) if proc.returncode in (0, 3) else {}
    design = None if _is_network(name) else load_design(name)
    return row(name, design, result, wall, "ok" if proc.returncode == 0 else f"exit {proc.returncode}")


def row(name, design, result, wall, status) -> dict:
    stages = result.get("stages", [])
    paper_iterations, paper_s = PAPER.get(name, (None, None))
    return {
        "design": name,
        "figure": result.get("figure") if design is None else design.doc["design"]["figure"],
        "status": status,
        "iterations": sum(s["iterations"] for s in stages),
        "evaluations": sum(s["evaluations"] for s in stages),
        "K": result.get("K") if design is None else design.doc["directrix"]["K"],
        "M": result.get("M"),
        "N": result.get("N"),
        "variables": sorted({v for s in stages for v in s.get("variables", [])}),
        "terms": sorted({t for s in stages for t in s["terms"]}),
        "time_s": sum(s["time_s"] for s in stages),
        "paper_iterations": paper_iterations,
        "paper_s": None if paper_s is None else float(paper_s),
        "compile_s": sum(s["compile_s"] for s in stages),
        "run_s": wall,
        "objective": result.get("objective"),
        "closure_error": result.get("closure_error"),
        "defect_angle_deg": result.get("defect_angle_deg"),
        "self_intersections": result.get("self_intersections"),
        "segments": result.get("segments"),
        "sheets": result.get("sheets"),
    }


def fmt(v, width):
    if v is None:
        text = "-"
    elif isinstance(v, float):
        text = f"{v:.3g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"
    elif isinstance(v, list):
        text = ",".join(v)
    else:
        text = str(v)
    return text[:width].ljust(width)


def main(argv=None) -> int:
    from ctubes.design import gallery

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="designs (default: the whole gallery)")
    parser.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    parser.add_argument("--cold", action="store_true", help="fresh process and empty compilation cache per design")
    parser.add_argument("--out", default=None, help="run folders (default: a temporary directory)")
    args = parser.parse_args(argv)
    names = args.names or gallery.names()
    rows = []
    cols = [("design", 24), ("figure", 6), ("status", 14), ("iterations", 10), ("paper_iterations", 16), ("K", 4),
            ("M", 4), ("N", 3), ("time_s", 8), ("paper_s", 7), ("run_s", 8), ("objective", 9), ("closure_error", 13),
            ("defect_angle_deg", 16), ("self_intersections", 18), ("segments", 8), ("sheets", 6), ("variables", 34),
            ("terms", 60)]
    print(" ".join(c.ljust(w) for c, w in cols))
    with tempfile.TemporaryDirectory() as tmp:
        out_root = Path(args.out) if args.out else Path(tmp)
        for name in names:
            r = (run_cold if args.cold else run_in_process)(name, out_root)
            rows.append(r)
            print(" ".join(fmt(r[c], w) for c, w in cols), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
