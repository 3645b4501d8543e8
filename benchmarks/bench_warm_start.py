"""Start-up of the compiled objective in a fresh process, with the caches warm (issue 17, item 3).

    python benchmarks/bench_warm_start.py [--design fig9-1] [--runs 5] [--cold] [--all | --gallery] [--stages]

Each run is a new Python process that imports ctubes, loads the design, builds the
:class:`ctubes.optimize.Problem`, and evaluates the objective once. It prints the median of
each phase: ``problem`` (building the Problem: spline matrix, term data, k-d trees, device
arrays), ``load`` (``Problem.compile()``: the saved executable loaded, :mod:`ctubes.optimize.exported`,
or traced, lowered and compiled when cold), ``first``
(the first value-and-gradient after it) and ``to first value`` = problem + load + first
(wall; also as CPU time of all threads, less inflated by load), the target of issue 17
(<= 50 ms for fig9-1 with warm caches). ``--cold`` runs each process with an empty cache
folder instead (target: a cold compile <= 2 s for any gallery design); ``--all`` runs every
Table 1 design, ``--gallery`` every built-in design (``ctubes.design.gallery``; a line network or a
design without stages is skipped). ``--stages`` also compiles the later stages of the design and
reports their time (``later stages``) and the sum over all stages (``all stages``, wall and CPU).
Wall times under load are inflated: the load average is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, {here!r})
from ctubes.design import gallery, load_design, stages, tube_params
from ctubes.optimize import Problem
from table1 import DESIGNS_DIR
t1 = time.perf_counter()
d = load_design(gallery.path({name!r}) if {name!r} in gallery.names() else DESIGNS_DIR / ({name!r} + ".toml"))
params, stage = tube_params(d), stages(d)[0]
t2 = time.perf_counter()
c2 = time.process_time()
prob = Problem(params, stage)
t3 = time.perf_counter()
prob.compile()
t4 = time.perf_counter()
prob.value_and_grad(prob.x0)
t5 = time.perf_counter()
c5 = time.process_time()
later = 0.0
if {stages!r}:
    for s in stages(d)[1:]:
        later += Problem(params, s).compile()
c6 = time.process_time()
print(json.dumps({{"import": t1 - t0, "design": t2 - t1, "problem": t3 - t2, "load": t4 - t3, "first": t5 - t4,
                  "to first value": t5 - t2, "CPU to first value": c5 - c2, "later stages": later,
                  "all stages": t4 - t3 + later, "CPU all stages": c6 - c2}}))
"""


def run_once(name: str, cache: str | None, all_stages: bool = False) -> dict:
    env = dict(os.environ)
    if cache is not None:
        env["CTUBES_CACHE_DIR"] = cache
    out = subprocess.run([sys.executable, "-c", CHILD.format(here=str(HERE), name=name, stages=all_stages)], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _designs(args) -> list[str]:
    from table1 import ROWS

    if not args.gallery:
        return [n for n, _ in ROWS] if args.all else [args.design]
    from ctubes.design import gallery, load_design, stages
    from ctubes.design.features import is_line_network
    from ctubes.errors import DesignError

    names = []
    for name in gallery.names():
        try:
            d = load_design(gallery.path(name))
        except DesignError:  # a tube network (ctubes.design.network)
            continue
        if stages(d) and not is_line_network(d):
            names.append(name)
    return names


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", default="fig9-1")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--cold", action="store_true", help="an empty cache folder for every process")
    ap.add_argument("--all", action="store_true", help="every Table 1 design")
    ap.add_argument("--gallery", action="store_true", help="every built-in design with stages")
    ap.add_argument("--stages", action="store_true", help="also compile the later stages")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    names = _designs(args)
    phases = ["import", "design", "problem", "load", "first", "to first value", "CPU to first value"]
    if args.stages:
        phases += ["later stages", "all stages", "CPU all stages"]
    print(f"{'design':24s} " + " ".join(f"{p + ' ms':>17s}" for p in phases) + f"   ({'cold' if args.cold else 'warm'},"
          f" median of {args.runs} processes)")
    for name in names:
        rows = []
        for _ in range(args.runs):
            if args.cold:
                with tempfile.TemporaryDirectory() as tmp:
                    rows.append(run_once(name, tmp, args.stages))
            else:
                if not rows:
                    run_once(name, None, args.stages)  # fill the caches
                rows.append(run_once(name, None, args.stages))
        med = {p: 1e3 * statistics.median(r[p] for r in rows) for p in phases}
        print(f"{name:24s} " + " ".join(f"{med[p]:17.1f}" for p in phases), flush=True)
    print(f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
