"""Time the stages of a default ``ctubes run`` (issue 17, item 4): optimization, then each output.

    python benchmarks/bench_run.py [DESIGN] [--repeats 3] [--profile]

Each repeat is a fresh process (``ctubes run DESIGN --out <tmp> -q``) after one unmeasured run that warms the
persistent compilation cache, so the numbers are those of a warm second run. The child wraps the output
writers with timers (tube.obj, renders, strip files and everything ``fabricate`` writes, history plot, feature
outputs, report, result.json); ``--profile`` also prints the run's slowest ctubes functions (cProfile,
cumulative). The renders are drawn on a second thread while the rest is written, and in a fresh process the sheet
files and history.png by a second process (:mod:`ctubes.runs.sidecar`; ``collect`` is the wait for it,
``sidecar_cpu_s`` its CPU time; ``CTUBES_SIDECAR=0`` writes them in-process), so the writers' times add up to
more than ``output_time_s``; ``output_without_nesting_s`` leaves out the sheet nesting (benchmarks/
bench_nesting.py times it). Targets: the whole run <= 2 s warm on a quiet 2-core machine, outputs <= 1 s. The load
average is printed: numbers taken on a loaded machine are inflated.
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

import numpy as np

#: (module, attribute) of the output writers timed in the child. ``render`` and ``write_history_plot`` run on the
#: pictures thread (:func:`ctubes.runs.pipeline.write_outputs`), alongside ``tube_metrics`` and ``fabricate`` (whose
#: parts follow it: nesting, the sheet files, the assembly map, supports.obj).
WRITERS = (("ctubes.runs.pipeline", "write_obj"), ("ctubes.runs.pipeline", "_render"),
           ("ctubes.runs.report", "write_history_plot"), ("ctubes.runs.pipeline", "tube_metrics"),
           ("ctubes.runs.pipeline", "_fabricate"), ("ctubes.fabrication.layout", "nest"),
           ("ctubes.fabrication.layout", "_write_sheets"), ("ctubes.fabrication.layout", "write_assembly_png"),
           ("ctubes.fabrication.layout", "write_supports_obj"), ("ctubes.runs.features", "write_features"),
           ("ctubes.runs.report", "write_report"), ("ctubes.runs.report", "view_iframe"),
           ("ctubes.runs.pipeline", "write_json"), ("ctubes.runs.pipeline", "_collect"))


def _child(design: str, out: str, profile: bool) -> int:
    import importlib

    t_start, c_start = time.perf_counter(), time.process_time()
    from ctubes.runs.sidecar import prestart

    prestart()  # as `ctubes run` does before it imports JAX (the wrappers below import the pipeline first)
    from ctubes.cli import main

    timings: dict[str, float] = {}

    def wrap(name, fn):
        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0
        return timed

    pipeline = importlib.import_module("ctubes.runs.pipeline")
    for mod, attr in WRITERS:
        m = importlib.import_module(mod)
        fn = wrap(attr.lstrip("_"), getattr(m, attr))
        setattr(m, attr, fn)
        if m is not pipeline and getattr(pipeline, attr, None) is not None:
            setattr(pipeline, attr, fn)  # imported into the pipeline's namespace
    t_import = time.perf_counter() - t_start
    if profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        code = prof.runcall(main, ["run", design, "--out", out, "-q"])
        pstats.Stats(prof, stream=sys.stderr).sort_stats("cumulative").print_stats("ctubes/", 25)
    else:
        code = main(["run", design, "--out", out, "-q"])
    result = json.loads((Path(out) / "result.json").read_text())
    stages = result.get("stages") or []
    out_s = result.get("output_time_s")
    import resource

    sidecar_cpu = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(json.dumps({"exit": code, "import_s": t_import, "process_s": time.perf_counter() - t_start,
                      "process_cpu_s": time.process_time() - c_start,  # every thread: less inflated by the load
                      "sidecar_cpu_s": sidecar_cpu.ru_utime + sidecar_cpu.ru_stime,
                      "total_time_s": result.get("total_time_s"), "output_time_s": out_s,
                      "output_without_nesting_s": None if out_s is None else out_s - timings.get("nest", 0.0),
                      "optimize_s": sum(s.get("time_s", 0.0) for s in stages),
                      "compile_s": sum(s.get("compile_s", 0.0) or 0.0 for s in stages), **timings}))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default="trefoil-lamp")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="print the slowest ctubes functions of one run")
    ap.add_argument("--child", nargs=2, metavar=("DESIGN", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return _child(*args.child, args.profile)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats + 1):
            out = str(Path(tmp) / f"run{k}")
            cmd = [sys.executable, __file__, "--child", args.design, out] + (["--profile"] if args.profile else [])
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if proc.returncode != 0 or not proc.stdout.strip():
                print(proc.stderr[-3000:], file=sys.stderr)
                return 1
            if k == 0:
                continue  # warms the compilation cache
            rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
            if args.profile and k == 1:
                print(proc.stderr[-6000:])
    print(f"ctubes run {args.design}: median of {args.repeats} warm runs, load average {os.getloadavg()[0]:.1f}")
    keys = ["process_s", "process_cpu_s", "sidecar_cpu_s", "import_s", "total_time_s", "optimize_s", "compile_s",
            "output_time_s", "output_without_nesting_s", *[a.lstrip("_") for _, a in WRITERS]]
    for key in keys:
        values = [r[key] for r in rows if r.get(key) is not None]
        if values:
            print(f"  {key:22s} {np.median(values):8.3f} s")
    print("targets: total_time_s <= 2 s warm on a quiet machine, output_time_s <= 1 s (nesting: benchmarks/"
          "bench_nesting.py)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
