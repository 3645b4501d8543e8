"""Start-up time of whole ``ctubes`` processes (issue 14): the median of several runs of each command.

    python benchmarks/bench_startup.py [--repeats 5]

Each command runs as ``python -m ctubes.cli ...`` (no shell shim in between), output discarded, after one
unmeasured run that warms the disk and the compilation cache. Targets: ``--help`` <= 0.5 s, ``examples``
<= 1 s, ``check trefoil-lamp`` <= 3 s warm. Numbers taken on a loaded machine are inflated: the load is
printed beside them.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

COMMANDS = (("--help", 0.5), ("examples", 1.0), ("check trefoil-lamp", 3.0))


def wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f}; median of {args.repeats} runs")
    print(f"{'command':24s} {'median s':>9s} {'min s':>7s} {'target s':>9s}")
    for command, target in COMMANDS:
        cmd = [sys.executable, "-m", "ctubes.cli", *command.split()]
        wall(cmd)
        times = [wall(cmd) for _ in range(args.repeats)]
        print(f"ctubes {command:17s} {np.median(times):9.2f} {min(times):7.2f} {target:9.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
