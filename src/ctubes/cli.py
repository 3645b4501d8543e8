"""The ``ctubes`` command: run, check, export designs, browse the built-in gallery, explore in the browser.

Exit codes (``ctubes.design.statuses.STATUSES``, docs/design-files.md): 0 every requested file written (status
``ok``, ``stalled``, ``max_iterations`` or ``self_intersecting``: read the status for whether it converged and
can be cut), 2 bad input refused before any work (invalid design, unreadable file, degenerate construction, a
symmetry the curve does not have), 3 a stage failed or the strip files could not be made (``failed``,
``fabrication_failed``, ``too_small``), 130 interrupted (checkpoint kept).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ctubes import __version__

__all__ = ["EXIT_BAD_INPUT", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_OPTIMIZATION", "main"]

EXIT_OK, EXIT_BAD_INPUT, EXIT_OPTIMIZATION, EXIT_INTERRUPTED = 0, 2, 3, 130


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ctubes", description="Design, optimize and fabricate C-tubes (tubes of exactly developable strips).",
        epilog="Start with `ctubes run` (the trefoil lamp of Fig. 1) or `ctubes examples`.")
    parser.add_argument("--version", action="version", version=f"ctubes {__version__}")
    sub = parser.add_subparsers(dest="command")

    def common(p, design=True):
        if design:
            p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                           help="change a design key before validation, e.g. --set stages.0.max_iterations=50 "
                                "(repeatable; VALUE in TOML syntax)")
        p.add_argument("--quiet", "-q", action="store_true", help="no progress output")
        p.add_argument("--json", action="store_true", help="print a machine-readable summary on stdout")

    run = sub.add_parser("run", help="optimize every stage of a design and write the outputs")
    run.add_argument("design", nargs="?", default=None,
                     help="a design file or a built-in example name (default: the trefoil lamp)")
    run.add_argument("--out", "-o", default=None, help="run folder (default: ./ctubes-out/<design-name>)")
    run.add_argument("--resume", action="store_true", help="continue an interrupted run from its checkpoint")
    run.add_argument("--max-iterations", type=int, default=None, metavar="N",
                     help="cap every stage's iteration limit (quick looks, tests)")
    common(run)

    check = sub.add_parser("check", help="validate a design and print what `run` would do")
    check.add_argument("design", nargs="?", default=None,
                       help="a design file or a built-in example name (default: the trefoil lamp)")
    check.add_argument("--max-iterations", type=int, default=None, metavar="N",
                       help="cap every stage's iteration limit, as `run --max-iterations` would")
    common(check)

    export = sub.add_parser("export", help="re-export a saved run with other fabrication options, no optimization")
    export.add_argument("result", help="a run folder, its result.json or a design.lock.toml")
    export.add_argument("--out", "-o", default=None, help="where to write (default: the run folder)")
    common(export)

    from ctubes.explorer.__main__ import add_arguments as explorer_arguments

    explore = sub.add_parser("explore", help="open the interactive design explorer in the browser (local server)")
    explorer_arguments(explore)

    from ctubes.runs.sweep_cli import add_arguments as sweep_arguments

    sweep_arguments(sub.add_parser("sweep", help="run many variants of a design (grid, random, bisection) on a "
                                                 "local process pool or a Dask cluster"))

    ex = sub.add_parser("examples", help="list the built-in designs, or write one out to start from")
    ex.add_argument("name", nargs="?", default=None,
                    help="a built-in design: print its file (with --write: copy it); none lists them all")
    ex.add_argument("--write", metavar="FILE", default=None, help="copy the design file to FILE")
    common(ex, design=False)
    return parser


def _print_json(data) -> None:
    from ctubes.runs.outcome import _jsonable
    print(json.dumps(_jsonable(data), indent=2))


def _summary_table(result: dict, out_dir) -> str:
    rows = [("design", result.get("design")), ("status", result.get("status")),
            ("objective", result.get("objective")), ("closure error", result.get("closure_error")),
            ("defect angle (deg)", result.get("defect_angle_deg")),
            ("max quad non-planarity", result.get("max_quad_nonplanarity")),
            ("min gluing edge", result.get("min_gluing_edge_length")),
            ("self-intersecting quads", result.get("self_intersections")),
            ("strips", result.get("strips")), ("segments", result.get("segments")),
            ("sheets", result.get("sheets")), ("time (s)", result.get("total_time_s"))]
    lines = []
    for n, s in enumerate(result.get("stages", [])):
        lines.append(f"  stage {n + 1} {s['name']}: {s['status']}, {s['iterations']} it, {s['evaluations']} ev, "
                     f"{s['time_s']:.2f} s, objective {s['objective']:.4g}")
    for k, v in rows:
        if isinstance(v, float):
            v = f"{v:.4g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}"
        lines.append(f"  {k:<24} {'-' if v is None else v}")
    for note in result.get("notes", []):
        lines.append(f"  note: {note}")
    lines.append(f"  outputs in {out_dir}/ (open report.html)")
    return "\n".join(lines)


def _describe(design, max_iterations=None) -> dict:
    from ctubes.design import build
    pre = design_preflight(design)  # first: what would fail the run is refused with its key path
    doc = design.doc
    p = build.tube_params(design)
    d, g = doc["directrix"], doc["generatrix"]
    src = d["curve"] or ("inline points" if d["points"] is not None else d["file"])
    info = {
        "design": design.name, "title": doc["design"]["title"], "figure": doc["design"]["figure"],
        "directrix": src, "closed": p.closed, "K": p.K, "M": p.M, "N": p.N,
        "generatrix": g["kind"] + (f" {g['sides']}-gon r={g['circumradius']:g}" if g["kind"] == "regular" else ""),
        "symmetry": None if doc["symmetry"] is None else (
            f"{doc['symmetry']['kind']}" + (f" order {doc['symmetry']['order']}"
                                            if doc["symmetry"]["kind"] == "rotation" else "")),
        "starts_from_state": doc.get("state") is not None,
        "stages": [{"name": s["name"], "variables": s["variables"],
                    "terms": [f"{t['name']} (w={t['weight']:g})" for t in s["terms"]],
                    "max_iterations": s["max_iterations"]} for s in design.stages],
        "fabrication": doc["fabrication"]["enabled"],
    }
    tube = p.tube()
    m = tube.metrics()
    info["initial"] = {"max_quad_nonplanarity": m["max_quad_nonplanarity"],
                       "closure_error": m.get("closure_error"), "defect_angle_deg": m.get("defect_angle_deg")}
    info["symmetry_check"] = pre["symmetry"]
    info["narrowest_strip"] = _narrowest(design, tube)
    return info


def design_preflight(design) -> dict:
    from ctubes.design.preflight import preflight
    return preflight(design)


def _narrowest(design, tube) -> dict | None:
    """The initial tube's narrowest strip once built at the design's size, against ``min_strip_width``."""
    if not design.doc["fabrication"]["enabled"]:
        return None
    from ctubes.core.metrics import narrowest_strip
    from ctubes.design.build import fabrication_options_for
    from ctubes.fabrication.options import resolve_scale
    options = fabrication_options_for(design, tube)
    return {"width": narrowest_strip(tube) * resolve_scale(tube, options), "units": options.units,
            "min_strip_width": float(design.doc["fabrication"]["min_strip_width"])}


def _network(source):
    """The network-design module when ``source`` is a network design (a ``[network]`` table), else None."""
    if "network" not in _peek(source):
        return None  # clearly a tube design: the network machinery (JAX, 0.2-0.5 s to import) is not needed
    try:
        from ctubes.design import network as network_design
    except ImportError:
        return None
    return network_design if network_design.is_network_design(source) else None


def _peek(source) -> str:
    """The text of a design file or gallery design; "network" (undecided) when it cannot be read here."""
    from ctubes.design import gallery
    try:
        path = Path(source)
        if not path.is_file() and source in gallery.names():
            path = gallery.path(source)
        if not path.is_file():
            return "network"
        with path.open("rb") as f:
            data = f.read(1 << 22)  # a bigger file is left to the loaders, which refuse it
        return data.decode("utf-8") if len(data) < 1 << 22 else "network"
    except (OSError, UnicodeError, ValueError):
        return "network"  # the loaders say what is wrong with it


def _check_network(module, source, args) -> int:
    spec = module.load_network_design(source, overrides=args.overrides)
    info = {"valid": True, "design": spec.name, "kind": "network", "tubes": int(len(spec.tubes)),
            "connectors": int(len(spec.positions)), "K": spec.K, "M": spec.M,
            "stages": [st.to_dict() for st in spec.stages], "saved_state": spec.state is not None}
    if args.json:
        _print_json(info)
    elif not args.quiet:
        print(f"{source}: valid network design {spec.name!r}: {info['tubes']} tubes between {info['connectors']} "
              f"connectors, K={spec.K}, M={spec.M} per tube")
        if spec.state is not None:
            print("  starts from the variables saved in [network.state] (a run's lock file)")
        for n, st in enumerate(spec.stages):
            print(f"  stage {n + 1} {st.name}: free {', '.join(st.variables)}; at most {st.max_iterations} iterations")
    return EXIT_OK


def _check(args) -> int:
    from ctubes.design import gallery, load_design
    source = args.design or gallery.DEFAULT
    if (module := _network(source)) is not None:
        return _check_network(module, source, args)
    design = load_design(source, overrides=args.overrides, max_iterations=args.max_iterations)
    info = _describe(design)
    if args.json:
        _print_json({"valid": True, **info})
        return EXIT_OK
    if args.quiet:
        return EXIT_OK
    print(f"{design.source}: valid design {design.name!r}" + (f" (Fig. {info['figure']})" if info["figure"] else ""))
    print(f"  directrix: {info['directrix']} ({'closed' if info['closed'] else 'open'}), K={info['K']}, "
          f"M={info['M']}; generatrix: {info['generatrix']} (N={info['N']})")
    if info["symmetry"]:
        sc = info["symmetry_check"]
        step = "" if sc["step"] is None else (f", step {sc['step']} (a turn of {360.0 * sc['step'] / sc['order']:g}"
                                               f" degrees per 1/{sc['order']} of the control points)")
        print(f"  symmetry: {info['symmetry']}{step}; the symmetrized initial directrix is {sc['distance']:.3g} "
              f"from the declared one ({sc['mismatch']:.2g} of the bounding-box diagonal)")
    if info["starts_from_state"]:
        print("  starts from the [state] table (a lock file of an earlier run)")
    ini = info["initial"]
    extra = "" if ini["defect_angle_deg"] is None else (f", defect angle {ini['defect_angle_deg']:.2f} deg, "
                                                        f"closure error {ini['closure_error']:.3g}")
    print(f"  initial tube: max quad non-planarity {ini['max_quad_nonplanarity']:.2e}{extra}")
    if not info["stages"]:
        print("  no stages: `run` writes the initial tube")
    for n, s in enumerate(info["stages"]):
        print(f"  stage {n + 1} {s['name'] or ''}: free {', '.join(s['variables'])}; terms {', '.join(s['terms'])}; "
              f"at most {s['max_iterations']} iterations")
    narrow = info["narrowest_strip"]
    if narrow is None:
        print("  fabrication: off")
    else:
        print(f"  fabrication: on; narrowest strip of the initial tube {narrow['width']:.3g} {narrow['units']}")
        if narrow["width"] < narrow["min_strip_width"]:
            print(f"  WARNING: that is under fabrication.min_strip_width = {narrow['min_strip_width']:g} "
                  f"{narrow['units']}: unless the optimization widens it, `run` writes no strip files (status "
                  "too_small); give the design a size in [units]", file=sys.stderr)
    return EXIT_OK


def _run(args) -> int:
    from ctubes.runs.sidecar import prestart
    prestart()  # the process that writes the sheet files imports its libraries while this one imports JAX
    from ctubes.design import gallery
    from ctubes.runs.pipeline import load_run
    from ctubes.runs.runner import run_kind
    kind = load_run(args.design or gallery.DEFAULT, overrides=args.overrides, max_iterations=args.max_iterations)
    if not args.quiet:
        print(f"ctubes {__version__}: running {kind.name!r} from {kind.source}", file=sys.stderr)
    return _report(run_kind(kind, args.out, resume=args.resume, quiet=args.quiet), args)


def _report(outcome, args) -> int:
    if args.json:
        summary = {k: v for k, v in outcome.result.items() if k not in ("params",)}
        if "stages" in summary:  # the per-iteration history stays in result.json
            summary["stages"] = [{k: v for k, v in s.items() if k != "history"} for s in summary["stages"]]
        _print_json({"status": outcome.status, "exit_code": outcome.exit_code, "message": outcome.message,
                     "out_dir": str(outcome.out_dir), **summary})
    elif not args.quiet and outcome.result:
        print(_summary_table(outcome.result, outcome.out_dir))
    if outcome.exit_code and outcome.message:
        print(f"ctubes: {outcome.message}", file=sys.stderr)
    return outcome.exit_code


def _export(args) -> int:
    from ctubes.runs.pipeline import export_result
    outcome = export_result(args.result, args.out, overrides=args.overrides, quiet=args.quiet)
    return _report(outcome, args)


def _explore(args) -> int:
    from ctubes.explorer.__main__ import run
    return run(args)


def _sweep(args) -> int:
    from ctubes.runs.sweep_cli import main as sweep_main
    return sweep_main(args)


def _examples(args) -> int:
    from ctubes.design import gallery
    from ctubes.design.schema import DesignError, did_you_mean
    if args.name is None:
        if args.json:
            _print_json([{"name": n, "summary": gallery.summary(n), "default": n == gallery.DEFAULT}
                         for n in gallery.names()])
            return EXIT_OK
        width = max(len(n) for n in gallery.names())
        for n in gallery.names():
            mark = " (default)" if n == gallery.DEFAULT else ""
            print(f"{n:<{width}}  {gallery.summary(n)}{mark}")
        return EXIT_OK
    if args.name not in gallery.names():
        raise DesignError(args.name, [("", f"no such example{did_you_mean(args.name, gallery.names())}; "
                                           "run `ctubes examples` for the list")])
    text = gallery.text(args.name)
    if args.write:
        from ctubes.io.atomic import atomic_write_text
        atomic_write_text(Path(args.write), text)
        if not args.quiet:
            print(f"wrote {args.write}: edit it, then `ctubes run {args.write}`", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return EXIT_OK


def main(argv=None) -> int:
    """Entry point of ``ctubes``; returns the exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_OK
    from ctubes.errors import CTubeError
    handlers = {"run": _run, "check": _check, "export": _export, "examples": _examples, "explore": _explore,
                "sweep": _sweep}
    try:
        return handlers[args.command](args)
    except KeyboardInterrupt:
        print("ctubes: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except CTubeError as exc:
        if getattr(args, "json", False):
            _print_json({"status": "bad_input", "exit_code": EXIT_BAD_INPUT, "message": str(exc)})
        print(f"ctubes: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"ctubes: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
