"""Speed of the discrete construction (Algorithm 1) on one thread.

Prints, for (M, N) = (199, 3), (2001, 6), (10001, 8): the sweep alone, the public checked
:func:`ctubes.construct` (numpy in, numpy out, every input check; issue 17: <= 6 ms at (10001, 8)), the whole
forward map from control points to vertices (spline sampling, bisecting planes,
generatrix placement, sweep), the value-and-gradient of a scalar of the vertices
with respect to the control points, and compile times. Medians of --repeat runs.

    python benchmarks/bench_construct.py [--repeat 50] [--json FILE] [--no-cache]

Targets (issue 2): forward <= 0.15 ms at (199, 3) and <= 5 ms at (10001, 8);
value-and-gradient <= 0.5 ms at (199, 3).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false"
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=50)
    parser.add_argument("--json", help="also write the rows as JSON")
    parser.add_argument("--no-cache", action="store_true", help="disable the persistent compilation cache")
    args = parser.parse_args(argv)
    if args.no_cache:
        os.environ["CTUBES_CACHE_DIR"] = "off"

    import jax
    import jax.numpy as jnp
    import numpy as np

    import ctubes
    from ctubes.core.generatrix import place_generatrix_jax
    from ctubes.core.mtube import bisector_normals_jax
    from ctubes.core.spline import sampling_matrix

    def timed(fn, *a):
        jax.block_until_ready(fn(*a))
        runs = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*a))
            runs.append(time.perf_counter() - t0)
        return float(np.median(runs)) * 1e3

    def compile_time(fn, *a):
        t0 = time.perf_counter()
        fn.lower(*a).compile()
        return time.perf_counter() - t0

    rows = []
    for M, N, K in [(199, 3, 18), (2001, 6, 60), (10001, 8, 200)]:
        S = jnp.asarray(sampling_matrix(K, M, closed=True))
        Q = jnp.asarray(ctubes.sample_curve("trefoil", K))
        profile = jnp.asarray(ctubes.regular_polygon(N, 0.3))
        apex = jnp.ones(M)

        def forward(Q, S=S, profile=profile, apex=apex):
            X = S @ Q
            P = bisector_normals_jax(X, True)
            G0 = place_generatrix_jax(X, profile, 0.0, 1.0, P[0])
            return ctubes.construct_jax(X, G0, P, apex)

        def scalar(Q, forward=forward):
            V = forward(Q)
            return jnp.sum(V[-1] ** 2) + jnp.mean(V**2)

        X = S @ Q
        P = bisector_normals_jax(X, True)
        G0 = place_generatrix_jax(X, profile, 0.0, 1.0, P[0])
        sweep = jax.jit(ctubes.construct_jax)
        fwd = jax.jit(forward)
        vg = jax.jit(jax.value_and_grad(scalar))
        row = {
            "M": M, "N": N, "K": K,
            "sweep_ms": None, "construct_ms": None, "forward_ms": None, "value_and_grad_ms": None,
            "compile_forward_s": compile_time(fwd, Q), "compile_value_and_grad_s": compile_time(vg, Q),
        }
        row["sweep_ms"] = timed(sweep, X, G0, P, apex)
        Xn, G0n = np.asarray(X), np.asarray(G0)
        row["construct_ms"] = timed(ctubes.construct, Xn, G0n)
        row["forward_ms"] = timed(fwd, Q)
        row["value_and_grad_ms"] = timed(vg, Q)
        rows.append(row)

    print(f"construction benchmark: one thread, median of {args.repeat} runs, jax {jax.__version__}, "
          f"compilation cache {'off' if args.no_cache else 'on'}")
    header = f"{'M':>6} {'N':>3} {'K':>4} {'sweep ms':>9} {'construct ms':>12} {'forward ms':>11} " \
             f"{'value+grad ms':>14} " \
             f"{'compile fwd s':>14} {'compile v+g s':>14}"
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['M']:>6} {r['N']:>3} {r['K']:>4} {r['sweep_ms']:>9.4f} {r['construct_ms']:>12.4f} "
              f"{r['forward_ms']:>11.4f} "
              f"{r['value_and_grad_ms']:>14.4f} {r['compile_forward_s']:>14.3f} {r['compile_value_and_grad_s']:>14.3f}")
    print("targets: forward <= 0.15 ms at (199, 3), <= 5 ms at (10001, 8); value+grad <= 0.5 ms at (199, 3); "
          "construct <= 6 ms at (10001, 8)")
    if args.json:
        from ctubes.io.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
