"""Speed of the self-intersection check (:mod:`ctubes.core.intersections`).

Trefoil M-tubes with an octagon, M = 500 ... 4000: a thin one (no intersections, the
common case) and a fat one (thousands of intersecting pairs). Prints the candidate
pairs of the broad phase, the pairs found and the wall time (median of --repeat).

    python benchmarks/bench_intersections.py [--repeat 3]

Target (issue 6): M = 2000, N = 8 in a second or two. On a shared machine times are inflated.
"""

from __future__ import annotations

import argparse
import time


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)

    import numpy as np

    import ctubes
    from ctubes.core.intersections import _candidate_pairs, self_intersections

    print(f"{'M':>6s} {'N':>3s} {'radius':>7s} {'quads':>7s} {'candidates':>11s} {'found':>7s} {'time [s]':>9s}")
    for M in (500, 1000, 2000, 4000):
        X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 40), M, closed=True)
        for radius in (0.3, 1.0):
            tube = ctubes.build_tube(X, ctubes.regular_polygon(8, radius))
            faces, _ = tube.faces()
            Q = tube.vertices.reshape(-1, 3)[faces]
            candidates = len(_candidate_pairs(Q.min(axis=1), Q.max(axis=1)))
            times = []
            for _ in range(args.repeat):
                start = time.perf_counter()
                found = self_intersections(tube)
                times.append(time.perf_counter() - start)
            print(f"{M:6d} {8:3d} {radius:7.2f} {len(faces):7d} {candidates:11d} {len(found):7d} "
                  f"{float(np.median(times)):9.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
