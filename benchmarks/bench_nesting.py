"""Nesting quality: sheets and utilisation of the raster packer and of sparrow (issue 12).

Three workloads, each optimized once through ``ctubes run`` (cached in ``--cache``, re-used from its
``design.lock.toml``) and then nested with each engine:

* ``lamp``: the trefoil lamp (600 x 400 mm sheets, 7 segments, zipper tabs);
* ``fig9-2``: Fig. 9's integer closure at a real size (tube radius 12 mm, like the lamp);
* ``fig21``: the 16-tube network of Fig. 21 (tabs, its own sheets).

For each it prints the sheets, the utilisation (part area over the area of the sheets used), the
area bound (part area over one sheet's usable area, inside the margins and above the calibration
square's band: no nesting can use fewer sheets than its ceiling) and the convex-hull bound (the same
with each part's convex hull: a guide, since curved parts nest into each other's hulls), and the
time of the fabrication plan (segmenting, parts and nesting): cold, with an empty nesting cache
(:mod:`ctubes.fabrication.nestcache`), and warm, the same plan again reading the cached nesting.

    python benchmarks/bench_nesting.py [--cache DIR] [--time-limit S] [--json FILE] [--only lamp,fig21]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely

WORKLOADS = {
    "lamp": ("trefoil-lamp", []),
    "fig9-2": ("fig9-2-integer-closure", ["units.tube_radius=12.0"]),
    "fig21": ("fig21-network", []),
}


def tubes_and_options(name: str, cache: Path):
    """The optimized tubes of a workload (run once, then read from its lock) and its fabrication options."""
    from ctubes.design import build
    from ctubes.runs.pipeline import load_run

    design, sets = WORKLOADS[name]
    out = cache / name
    lock = out / "design.lock.toml"
    if not lock.is_file():
        cmd = [sys.executable, "-m", "ctubes.cli", "run", design, "--out", str(out), "--quiet"]
        for s in sets:
            cmd += ["--set", s]
        subprocess.run(cmd, check=True)
    kind = load_run(lock)
    state = kind.initial()
    if hasattr(kind, "spec"):  # a network
        from ctubes.fabrication import FabricationOptions
        from ctubes.network.problem import network_tubes

        spec = kind.spec
        return network_tubes(spec, state), FabricationOptions.from_dict({"scale": spec.unit_mm, **spec.fabrication})
    return [state.tube()], build.fabrication_options(kind.design.doc)


def measure(tubes, opts, engine: str, time_limit: float) -> dict:
    """One workload nested with ``engine``: cold (an empty nesting cache) and warm (the same call again)."""
    from ctubes.fabrication import nestcache, plan
    from ctubes.fabrication.layout import _usable

    o = dataclasses.replace(opts, nesting=engine, nest_time=time_limit)
    with tempfile.TemporaryDirectory() as folder:
        real, nestcache.folder = nestcache.folder, lambda: Path(folder)
        try:
            times = []
            for _ in range(2):
                t0 = time.perf_counter()
                p = plan(tubes if len(tubes) > 1 else tubes[0], o)
                times.append(time.perf_counter() - t0)
        finally:
            nestcache.folder = real
    outlines = [seg.outline for seg in p["segments"]]
    area = sum(abs(shapely.area(shapely.Polygon(P))) for P in outlines)
    hull = sum(shapely.area(shapely.convex_hull(shapely.Polygon(P))) for P in outlines)
    W, H, _ = _usable(o)  # where parts go: inside the margins, above the calibration square's band
    sheets = p["result"].sheets
    return {"engine": engine, "parts": len(outlines), "sheets": sheets,
            "utilisation": area / (sheets * o.sheet_width * o.sheet_height),
            "area_bound": area / (W * H), "hull_bound": hull / (W * H), "time_s": times[0], "warm_s": times[1]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default="ctubes-out/bench-nesting", help="run folders of the optimized designs")
    ap.add_argument("--time-limit", type=float, default=20.0, help="sparrow's seconds per workload")
    ap.add_argument("--only", default="", help="comma-separated workloads (default: all)")
    ap.add_argument("--json", default="", help="also write the rows here")
    args = ap.parse_args(argv)
    names = [n for n in WORKLOADS if not args.only or n in args.only.split(",")]
    rows = []
    print(f"{'workload':8} {'engine':8} {'parts':>5} {'sheets':>6} {'util %':>7} {'area bd':>8} {'hull bd':>8} "
          f"{'time s':>7} {'warm s':>7}")
    for name in names:
        tubes, opts = tubes_and_options(name, Path(args.cache))
        for engine in ("raster", "auto"):
            r = {"workload": name, **measure(tubes, opts, engine, args.time_limit)}
            rows.append(r)
            print(f"{name:8} {engine:8} {r['parts']:5d} {r['sheets']:6d} {100 * r['utilisation']:7.1f} "
                  f"{r['area_bound']:8.2f} {r['hull_bound']:8.2f} {r['time_s']:7.1f} {r['warm_s']:7.2f}", flush=True)
        base, new = rows[-2], rows[-1]
        print(f"{name:8} gain     utilisation x{new['utilisation'] / base['utilisation']:.2f}, "
              f"sheets {base['sheets']} -> {new['sheets']} (area bound {int(np.ceil(new['area_bound'] - 1e-9))})")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
