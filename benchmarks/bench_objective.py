"""Time one value-and-gradient of the Table 1 objectives, and its parts.

    python benchmarks/bench_objective.py [--repeats 300] [--threads 1] [--sizes 199 1000 1999 10000]

Prints, per design: free variables, compile time (tracing + lowering + XLA or
cache load), and the median wall time of the forward construction, of the
objective value, and of value-and-gradient through :class:`ctubes.optimize.Problem`
(including the host round trip the solver pays). Then the scaling in M of the
Fig. 9 (1) objective (control points, target fit, closure; M - 1 a multiple of 3)
and the ratio to M = 1000 (issue 17: at most 12x at M = 10000). ``--threads 1``
pins XLA to one thread (set before JAX starts). Numbers taken on a loaded machine
are inflated; the CPU column is less so.
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=300)
    ap.add_argument("--threads", type=int, default=1, help="1: one XLA CPU thread (Eigen single-threaded); 0: JAX default")
    ap.add_argument("--only", nargs="*", help="design name prefixes")
    ap.add_argument("--sizes", nargs="*", type=int, default=[199, 1000, 1999, 10000],
                    help="directrix sizes M of the Fig. 9 (1) scaling table (none: skip it)")
    args = ap.parse_args(argv)
    if args.threads:
        # XLA's CPU client has no thread-count flag (a bare intra_op_parallelism_threads=N is ignored): one
        # thread is what the Eigen switch gives
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ctubes.design import load_design, stages, tube_params
    from ctubes.optimize import Problem
    from table1 import DESIGNS_DIR as ROWS_DIR
    from table1 import ROWS, make_row

    designs = [make_row(name, None).design for name, _ in ROWS if name.startswith("fig9") or name == "fig12-r0.205"]
    if args.only:
        designs = [d for d in designs if any(d.name.startswith(p) for p in args.only)]

    def timed(fn, n):
        """(median wall ms, mean CPU ms) over n calls; CPU time is less inflated by other processes."""
        fn()
        walls = []
        c0 = time.process_time()
        for _ in range(n):
            t0 = time.perf_counter()
            fn()
            walls.append(time.perf_counter() - t0)
        return 1e3 * float(np.median(walls)), 1e3 * (time.process_time() - c0) / n

    def bench(d):
        prob = Problem(tube_params(d), stages(d)[0])
        compile_s = prob.compile()
        x = jnp.asarray(prob.x0)
        forward = jax.jit(lambda x, c: prob.state(x, c)["V"])
        value = jax.jit(lambda x, c: prob.objective(x, c)[0])
        t_fwd = timed(lambda: forward(x, prob.consts).block_until_ready(), args.repeats)
        t_val = timed(lambda: value(x, prob.consts).block_until_ready(), args.repeats)
        t_vg = timed(lambda: prob.value_and_grad(prob.x0), args.repeats)
        return prob.x0.size, compile_s, t_fwd, t_val, t_vg

    print(f"{'design':14s} {'free':>5s} {'compile s':>9s} {'forward ms':>15s} {'value ms':>15s} "
          f"{'val+grad ms':>15s}   (wall median / CPU mean)")
    for d in designs:
        n, compile_s, t_fwd, t_val, t_vg = bench(d)
        cells = " ".join(f"{w:7.3f}/{c:7.3f}" for w, c in (t_fwd, t_val, t_vg))
        print(f"{d.name:14s} {n:5d} {compile_s:9.2f} {cells}")
    if args.sizes:
        print("\nscaling in M, fig9-1 objective")
        print(f"{'M':>6s} {'compile s':>9s} {'val+grad ms':>17s} {'CPU / M=1000':>12s}")
        base = None
        for M in args.sizes:
            d = load_design(ROWS_DIR / "fig9-1.toml", overrides=[f"directrix.M={M}"])
            prob = Problem(tube_params(d), stages(d)[0])
            compile_s = prob.compile()
            wall, cpu = timed(lambda prob=prob: prob.value_and_grad(prob.x0), max(10, args.repeats * 199 // M))
            base = cpu if M == 1000 else base
            ratio = f"{cpu / base:12.1f}" if base else f"{'':12s}"
            print(f"{M:6d} {compile_s:9.2f} {wall:8.3f}/{cpu:8.3f} {ratio}")
    print(f"(median of {args.repeats} calls; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
