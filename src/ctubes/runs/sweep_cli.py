"""The ``ctubes sweep`` subcommand: its arguments and its handler (exit codes as for ``ctubes run``).

Exit code 0 when every design's run exits 0, 3 when some do not (their rows say why) or a bisection does not
converge, 130 when interrupted (``--resume`` continues), 2 for bad input in the sweep itself.
"""

from __future__ import annotations

import sys

from ctubes.design.statuses import EXIT_INTERRUPTED, EXIT_OK, EXIT_OPTIMIZATION  # numpy-free: `ctubes --help` is quick

__all__ = ["add_arguments", "main"]


def add_arguments(p) -> None:
    """Add the ``sweep`` arguments to an argparse (sub)parser."""
    p.add_argument("design", nargs="?", default=None,
                   help="a design file or a built-in example name (default: the trefoil lamp)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY.PATH=V1,V2,...",
                   help="values of a design key (the paths of --set); repeat for a product grid")
    p.add_argument("--random", action="append", default=[], metavar="KEY.PATH=LO:HI",
                   help="uniform random values of a numeric key (with --samples)")
    p.add_argument("--samples", type=int, default=0, metavar="N", help="number of random draws")
    p.add_argument("--seed", type=int, default=0, help="seed of the random draws (default 0)")
    p.add_argument("--bisect", default=None, metavar="KEY.PATH=LO:HI",
                   help="find where --until's metric crosses its value for this key in [LO, HI]")
    p.add_argument("--until", default=None, metavar="METRIC=VALUE",
                   help="with --bisect, e.g. defect_angle_deg=0 (angles compared modulo 360)")
    p.add_argument("--tol", type=float, default=1e-6, help="with --bisect: bracket width to stop at (default 1e-6)")
    p.add_argument("--max-runs", type=int, default=40, metavar="N", help="with --bisect: at most N runs")
    p.add_argument("--workers", "-j", type=int, default=None, metavar="N",
                   help="processes (default 1), one design and one thread each")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on this dask.distributed scheduler (pip install 'ctubes[cluster]')")
    p.add_argument("--dask", action="store_true", help="start a local Dask cluster of --workers processes")
    p.add_argument("--out", "-o", default=None, help="sweep folder (default: ./ctubes-sweep/<design-name>)")
    p.add_argument("--resume", action="store_true", help="run only the designs not finished in --out")
    p.add_argument("--max-iterations", type=int, default=None, metavar="N", help="cap every stage's iterations")
    p.add_argument("--no-fabrication", action="store_true", help="skip the fabrication files of every design")
    p.add_argument("--metrics", default=None, metavar="M1,M2",
                   help="metrics plotted in sweep.html (default objective,closure_error,defect_angle_deg,time_s)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="change a key of every design (repeatable)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the rows as JSON on stdout")


def _spec(args, file_spec):
    from ctubes.errors import InvalidInputError
    from ctubes.runs.sweep_spec import Bisection, SweepSpec, parse_bisect, parse_grid, parse_random, parse_until

    if args.bisect or args.until:
        if not (args.bisect and args.until):
            raise InvalidInputError("--bisect KEY=LO:HI and --until METRIC=VALUE go together")
        key, lo, hi = parse_bisect(args.bisect)
        metric, value = parse_until(args.until)
        return SweepSpec(bisect=Bisection(key, lo, hi, metric, value, args.tol, args.max_runs))
    if args.grid or args.random:
        return SweepSpec(grid=parse_grid(args.grid), random=parse_random(args.random), samples=args.samples,
                         seed=args.seed)
    if file_spec is None:
        raise InvalidInputError("sweep: nothing to vary; give --grid KEY=V1,V2, --random KEY=LO:HI --samples N, "
                                "--bisect KEY=LO:HI --until METRIC=VALUE or a [sweep] table in the design file")
    return file_spec


def main(args) -> int:
    """Run ``ctubes sweep``; returns the exit code."""
    import json

    from ctubes.design import gallery
    from ctubes.runs.outcome import jsonable
    from ctubes.runs.sweep import load_sweep_design, run_sweep

    source = args.design or gallery.DEFAULT
    _, file_spec = load_sweep_design(source, args.overrides, args.max_iterations)
    spec = _spec(args, file_spec)
    result = run_sweep(source, spec, args.out, overrides=args.overrides, workers=args.workers,
                       scheduler=args.scheduler, dask=args.dask, resume=args.resume,
                       max_iterations=args.max_iterations, fabrication=False if args.no_fabrication else None,
                       quiet=args.quiet, metrics=args.metrics.split(",") if args.metrics else None)
    if args.json:
        print(json.dumps(jsonable({"rows": result.rows, "bisection": result.bisection,
                                   "interrupted": result.interrupted, "out_dir": result.out_dir}), indent=2))
    if not args.quiet:
        _summary(result)
    if result.interrupted:
        return EXIT_INTERRUPTED
    if result.bisection is not None and not result.bisection["converged"]:
        return EXIT_OPTIMIZATION
    return EXIT_OPTIMIZATION if result.failed else EXIT_OK


def _summary(result) -> None:
    n, bad = len(result.rows), result.failed
    print(f"ctubes sweep: {n - len(bad)} of {n} designs ok in {result.wall_s:.1f} s ({result.backend}); "
          f"{result.out_dir}/sweep.html", file=sys.stderr)
    for r in bad[:10]:
        print(f"  {r['id']}: {r['status']}: {str(r.get('error') or '').splitlines()[0][:200]}", file=sys.stderr)
    b = result.bisection
    if b:
        state = "converged" if b["converged"] else "not converged"
        print(f"  bisection: {b['metric']} = {b['value']:g} at {b['key']} = {b['found']!r} ({state}, {b['runs']} "
              f"runs, bracket {b['bracket']}) {b['message']}", file=sys.stderr)
    if result.interrupted:
        print(f"  interrupted: continue with `ctubes sweep ... --out {result.out_dir} --resume`", file=sys.stderr)
