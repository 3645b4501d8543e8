"""``ctubes sweep`` speed: 24 trefoil lamps (circumradius x sides x K) on 1 worker, 2 workers, a 2-worker LocalCluster.

    python benchmarks/bench_sweep.py [--max-iterations N] [--fabrication] [--configs 1,2,dask2] [--json FILE]

Every configuration starts from its own empty compilation cache, so each pays the same compilations: the first
design of each shape (sides x K: 12 shapes) compiles, the others of that shape read the cache. Columns: wall time
of the sweep (process start-up included), speed-up over 1 worker, the summed per-design run times, and the share
of compile time in the run time of the designs that were not the first of their shape ("compile after first";
target <= 10 %) and of those that were. Target: >= 1.8x on 2 workers on an otherwise idle 2-core machine; the load
average is printed, since other processes on the machine take cores away. On a busy machine the CPU columns tell
more than the wall times: "CPU s" is the CPU time of the whole sweep (this process and every worker process, all
threads), "design CPU" the sum of the designs' own CPU seconds (``cpu_s`` of each row); with no work done twice
and one thread per design, both stay the same from 1 to 2 workers.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

from ctubes.io.atomic import atomic_write_text
from ctubes.runs.sweep import run_sweep
from ctubes.runs.sweep_exec import row_ok
from ctubes.runs.sweep_spec import SweepSpec

GRID = {"generatrix.circumradius": [0.2, 0.3], "generatrix.sides": [3, 4, 5], "directrix.K": [12, 18, 24, 30]}
CONFIGS = {"1": {"workers": 1}, "2": {"workers": 2}, "dask2": {"workers": 2, "dask": True}}
LABELS = {"1": "1 worker (process pool)", "2": "2 workers (process pool)", "dask2": "2 workers (Dask LocalCluster)"}


def _shape(row) -> tuple:
    return row["generatrix.sides"], row["directrix.K"]


def _compile_shares(rows) -> tuple[float, float]:
    """Compile share of the run time: (designs after the first of their shape, first designs of a shape).

    The first of a shape is the one that finished first (on 2 workers two of a shape may both compile).
    """
    seen, first, later = set(), [], []
    for r in sorted(rows, key=lambda r: r["finished_at"]):
        (later if _shape(r) in seen else first).append(r)
        seen.add(_shape(r))

    def share(rs):
        total = sum(r["time_s"] for r in rs)
        return sum(r["compile_s"] for r in rs) / total if total else float("nan")

    return share(later), share(first)


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the sweep's worker processes, once closed)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def run_config(name: str, out: Path, max_iterations: int, fabrication: bool) -> dict:
    cache = tempfile.mkdtemp(prefix=f"ctubes-bench-cache-{name}-")
    os.environ["CTUBES_CACHE_DIR"] = cache  # the workers start after this: they all share this empty cache
    load = os.getloadavg()[0]
    t0, cpu0 = time.perf_counter(), _cpu_seconds()
    order: dict = {}

    res = run_sweep("trefoil-lamp", SweepSpec(grid=GRID), out / name, max_iterations=max_iterations,
                    fabrication=fabrication, quiet=True, html=False, **CONFIGS[name])
    wall, cpu = time.perf_counter() - t0, _cpu_seconds() - cpu0
    # sweep.json is rewritten after each design: the run folders' result.json times give the finishing order
    for r in res.rows:
        order[r["id"]] = (out / name / r["run"] / "result.json").stat().st_mtime
    rows = [{**r, "finished_at": order[r["id"]]} for r in res.rows]
    later, first = _compile_shares(rows)
    return {"config": name, "label": LABELS[name], "wall_s": wall, "designs": len(rows),
            "ok": sum(row_ok(r) for r in rows), "design_time_s": sum(r["time_s"] or 0 for r in rows),
            "cpu_s": cpu, "design_cpu_s": sum(r.get("cpu_s") or 0 for r in rows),
            "compile_share_after_first": later, "compile_share_first": first, "load_before": load,
            "load_after": os.getloadavg()[0]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-iterations", type=int, default=100, help="cap of the closure stage (default 100)")
    ap.add_argument("--fabrication", action="store_true", help="also write every design's fabrication files")
    ap.add_argument("--configs", default="1,2,dask2", help="which of 1, 2, dask2 to run, in order")
    ap.add_argument("--out", default=None, help="where the sweeps go (default: a temporary folder)")
    ap.add_argument("--json", default=None, help="also write the table as JSON")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="ctubes-bench-sweep-"))
    print(f"24 trefoil lamps ({' x '.join(f'{k} {v}' for k, v in GRID.items())}), max {args.max_iterations} "
          f"iterations, fabrication {'on' if args.fabrication else 'off'}; {os.cpu_count()} cores; out {out}")
    results = []
    for name in args.configs.split(","):
        results.append(run_config(name, out, args.max_iterations, args.fabrication))
        r = results[-1]
        print(f"  {r['label']}: {r['wall_s']:.1f} s, {r['ok']}/{r['designs']} usable (load {r['load_before']:.1f} -> "
              f"{r['load_after']:.1f})", file=sys.stderr)
    base = next((r["wall_s"] for r in results if r["config"] == "1"), None)
    header = (f"{'configuration':<32} {'wall s':>8} {'speed-up':>9} {'design s':>9} {'CPU s':>7} {'design CPU':>11} "
              f"{'compile after first':>20} {'compile first':>14} {'load':>10}")
    print(header)
    print("-" * len(header))
    for r in results:
        r["speedup"] = base / r["wall_s"] if base else None
        speed = "-" if r["speedup"] is None else f"{r['speedup']:.2f}x"
        print(f"{r['label']:<32} {r['wall_s']:>8.1f} {speed:>9} {r['design_time_s']:>9.1f} {r['cpu_s']:>7.1f} "
              f"{r['design_cpu_s']:>11.1f} "
              f"{100 * r['compile_share_after_first']:>19.1f}% {100 * r['compile_share_first']:>13.1f}% "
              f"{r['load_before']:>4.1f}-{r['load_after']:<4.1f}")
    if args.json:
        atomic_write_text(Path(args.json), json.dumps(results, indent=2) + "\n")
    return 0 if all(r["ok"] == r["designs"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
