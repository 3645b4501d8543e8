"""Speed of the fabrication pipeline: unrolling, labelling and packing, then writing the files.

Two workloads (issue 4):

* ``lamp``: the Fig. 1 trefoil lamp, an M-tube closing at a 240-degree defect angle so its
  three strips chain into one (see :func:`ctubes.fabrication.samples.closing_trefoil`), cut
  into about 7 segments, glue tabs, on 600 x 400 mm sheets.
* ``network``: 16 open tubes with a square profile (64 strips) cut into about 100 segments,
  like the 16-tube network of Fig. 21.

Prints the median time of each phase over --repeat runs (the target is under 2 s for the
sum of unroll + segment + parts/labels + pack), the counts, and the file writing time.

    python benchmarks/bench_fabrication.py [--repeat 3] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time


def lamp():
    from ctubes.fabrication import FabricationOptions
    from ctubes.fabrication.samples import closing_trefoil

    tube = closing_trefoil(M=199)
    # Tube radius 15 mm: 7 segments of the one strip fit 600 x 400 mm sheets.
    opts = FabricationOptions(tube_radius=15.0, joining="tabs", segments=7)
    return tube, opts


def network():
    import numpy as np

    import ctubes
    from ctubes.fabrication import FabricationOptions

    rng = np.random.default_rng(21)
    tubes = []
    for _ in range(16):
        a, b = rng.normal(size=3), rng.normal(size=3)
        b = a + 4.0 * (b - a) / np.linalg.norm(b - a)
        bend = 0.6 * rng.normal(size=3)
        t = np.linspace(0, 1, 6)[:, None]
        Q = (1 - t) * a + t * b + np.sin(np.pi * t) * bend
        X = ctubes.sample_spline(Q, 120, closed=False)
        tubes.append(ctubes.build_tube(X, ctubes.regular_polygon(4, 0.25)))
    opts = FabricationOptions(scale=40.0, joining="tabs", segments=100)
    return tubes, opts


def run_phases(tube, opts):
    from ctubes.fabrication import layout, parts

    tubes = layout._as_tubes(tube)
    times = {}
    c0 = time.process_time()
    t0 = time.perf_counter()
    scale = layout.resolve_scale(tubes[0], opts)
    chains = []
    for k, tb in enumerate(tubes):
        first = sum(fc.kind == "strip" for fc in chains)
        chains += layout.unroll_chains(tb, opts, first, k if len(tubes) > 1 else None)[0]
    t1 = time.perf_counter()
    segments, _ = layout.segment_chains(chains, opts, scale)
    t2 = time.perf_counter()
    # Parts first, then the labels of every segment: the same work as build_parts with labels on
    # (a segment's labels only need its own outline, holes, slits and the neighbours' ids).
    no_labels = dataclasses.replace(opts, labels=False)
    for k, tb in enumerate(tubes):
        layout.build_parts(segments, tb, no_labels, scale, k)
    t2b = time.perf_counter()
    if opts.labels:
        for seg in segments:
            parts._label_segment(seg, opts, segments, None)
    t3 = time.perf_counter()
    sheets = layout.pack_segments(segments, opts)
    t4 = time.perf_counter()
    times.update(unroll=t1 - t0, segment=t2 - t1, parts=t2b - t2, labels=t3 - t2b, parts_labels=t3 - t2,
                 pack=t4 - t3)
    times["total"] = t4 - t0
    # CPU time of this process: less sensitive than wall time to other work on a shared machine.
    times["cpu_total"] = time.process_time() - c0
    return times, {"chains": len(chains), "segments": len(segments), "sheets": sheets,
                   "labels_placed": sum(len(s.labels) for s in segments)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", help="also write the rows as JSON")
    args = parser.parse_args(argv)

    import numpy as np

    from ctubes.fabrication import fabricate

    rows = []
    for name, make in (("lamp", lamp), ("network", network)):
        tube, opts = make()
        runs = [run_phases(tube, opts) for _ in range(args.repeat)]
        med = {k: float(np.median([r[0][k] for r in runs])) for k in runs[0][0]}
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = fabricate(tube, opts, tmp)
            write = time.perf_counter() - t0 - med["total"]
        rows.append({"workload": name, **runs[0][1], **med, "write_files": write,
                     "material_use_mean": float(np.mean(res.material_use)), "target_s": 2.0,
                     "ok": min(med["total"], med["cpu_total"]) < 2.0})
    cols = ["workload", "chains", "segments", "sheets", "labels_placed", "unroll", "segment", "parts", "labels",
            "parts_labels", "pack",
            "total", "cpu_total", "write_files", "material_use_mean", "ok"]
    print("  ".join(f"{c:>12}" for c in cols))
    for r in rows:
        print("  ".join(f"{r[c]:>12.3f}" if isinstance(r[c], float) else f"{r[c]!s:>12}" for c in cols))
    print("times in seconds (median of --repeat): wall clock, and CPU time of this process (cpu_total);")
    print("ok = under the 2 s target; measured on this machine, possibly under shared load")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
