"""Smooth C-tubes (Appendix B): solver cost and accuracy against tolerance, and discrete convergence.

Prints two tables:

1. ``solve_smooth_ctube`` on the trefoil (normal planes, a = 1: a smooth M-tube) and on a
   helix with tilted planes and a varying apex function, for rtol = 1e-6 ... 1e-12:
   wall time, right-hand-side evaluations and the developability residual det(T, R, R')
   of eq. (17) (R' from differences of the dense output);
2. the max distance between Algorithm 1 (with :func:`ctubes.variants.smooth.discrete_inputs`) and
   the smooth gluing curves, by M, with the observed order of convergence.

    python benchmarks/bench_smooth.py [--json FILE]

Times are wall-clock on whatever machine runs it; on a shared machine they are inflated.
"""

from __future__ import annotations

import argparse
import json
import time


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", help="also write the rows as JSON")
    args = parser.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import numpy as np

    import ctubes
    from ctubes.core.curves import curve_function
    from ctubes.variants.smooth import developability_residual, discrete_inputs, solve_smooth_ctube

    trefoil, _ = curve_function("trefoil")
    helix, _ = curve_function("helix", radius=1.0, pitch=0.8, turns=1.0)
    n = 4

    def tilted(t):
        d = jax.jacfwd(helix)(t)
        T = d / jnp.linalg.norm(d)
        tilt = 0.25 * jnp.stack([jnp.sin(2 * t + jnp.arange(n)), jnp.cos(3 * t - jnp.arange(n)),
                                 0.3 * jnp.ones(n)], -1)
        return T[None, :] + tilt

    def apex(t):
        return 1.0 + 0.4 * jnp.sin(2 * jnp.pi * t)

    def generatrix(curve, planes):
        X0 = np.asarray(curve(0.0))
        P0 = np.broadcast_to(np.asarray(planes(0.0)) if planes else np.asarray(jax.jacfwd(curve)(0.0)), (n, 3))
        out = []
        for i, p in enumerate(P0):
            p = p / np.linalg.norm(p)
            u = np.cross(p, [0.0, 0.0, 1.0])
            u /= np.linalg.norm(u)
            angle = 2 * np.pi * i / n + 0.3
            out.append(X0 + 0.25 * (np.cos(angle) * u + np.sin(angle) * np.cross(p, u)))
        return np.array(out)

    cases = {"trefoil M-tube": (trefoil, None, None), "helix tilted planes, a(t)": (helix, tilted, apex)}
    rows = []
    header = "max |det(T,R,R')|"
    print(f"{'case':28s} {'rtol':>8s} {'time [s]':>9s} {'nfev':>7s} {header:>19s}")
    for name, (curve, planes, a) in cases.items():
        G0 = generatrix(curve, planes)
        t_check = np.linspace(0.05, 0.95, 37)
        solve_smooth_ctube(curve, G0, [0.0, 0.5], planes, a, rtol=1e-4, atol=1e-6)  # compile
        for rtol in (1e-6, 1e-8, 1e-10, 1e-12):
            start = time.perf_counter()
            sol = solve_smooth_ctube(curve, G0, np.linspace(0, 1, 400), planes, a, rtol=rtol, atol=rtol * 1e-2)
            elapsed = time.perf_counter() - start
            res = float(np.abs(developability_residual(sol, curve, t_check)).max())
            rows.append({"case": name, "rtol": rtol, "time_s": elapsed, "nfev": sol.nfev, "residual": res})
            print(f"{name:28s} {rtol:8.0e} {elapsed:9.3f} {sol.nfev:7d} {res:19.2e}")

    print(f"\n{'M':>6s} {'max |discrete - smooth|':>24s} {'order':>7s}")
    G0 = generatrix(helix, tilted)
    previous = None
    conv = []
    for M in (26, 51, 101, 201, 401, 801, 1601):
        t = np.linspace(0, 1, M)
        smooth = solve_smooth_ctube(helix, G0, t, tilted, apex, rtol=1e-12, atol=1e-14).vertices
        X, P, av = discrete_inputs(helix, t, tilted, apex)
        err = float(np.abs(ctubes.construct(X, G0, P, av) - smooth).max())
        order = None if previous is None else float(np.log2(previous / err))
        conv.append({"M": M, "error": err, "order": order})
        print(f"{M:6d} {err:24.3e} {'' if order is None else f'{order:7.3f}'}")
        previous = err
    if args.json:
        from ctubes.io.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps({"solver": rows, "convergence": conv}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
