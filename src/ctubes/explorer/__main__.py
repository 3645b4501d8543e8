"""``python -m ctubes.explorer [DESIGN | EXAMPLE] [--host H] [--port P] [--open] [--out DIR]``.

The same as ``ctubes explore``; also ``--snapshot FILE.html`` writes the design's
standalone HTML snapshot and exits (for a tube network, Fig. 21, too: its tubes and
connectors as designed, or as a run's ``design.lock.toml`` saved them).
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The explorer's command-line arguments (shared with ``ctubes explore``)."""
    parser.add_argument("design", nargs="?", default=None,
                        help="design file, gallery example or built-in curve name (default: trefoil)")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=0, help="0 picks a free port (default)")
    parser.add_argument("--open", action="store_true", help="open the page in the default browser")
    parser.add_argument("--out", default=".", help="folder for Save and Export (default: current folder)")
    parser.add_argument("--snapshot", metavar="FILE.html", help="write a standalone HTML snapshot and exit")


def run(args: argparse.Namespace) -> int:
    """Serve the explorer (blocking) or write a snapshot; returns the exit code."""
    from ctubes.errors import CTubeError

    try:
        if args.snapshot:
            from ctubes.viz.snapshot import write_html

            network = _network_view(args.design)
            if network is not None:  # a tube network is not edited here, but it can be looked at
                name, tubes, meshes = network
                write_html(tubes, args.snapshot, title=name, extra_meshes=meshes)
            else:
                from ctubes.explorer.pipeline import build
                from ctubes.explorer.resolve import resolve_design

                design, base = resolve_design(args.design)
                # A design with [state] (a design.lock.toml) is drawn as locked; say which one the picture is.
                which = ("locked state ([state])" if base is not None and base.state is not None else
                         "initial state, not optimized (no [state]; `ctubes run` writes design.lock.toml)")
                write_html(build(design).tube, args.snapshot, title=f"{design.name}: {which}")
                print(f"{design.name}: {which}")
            print(f"wrote {args.snapshot}")
            return 0
        from ctubes.explorer.server import serve

        serve(args.design, host=args.host, port=args.port, open_browser=args.open, out_dir=args.out)
    except CTubeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def _network_view(source):
    """``(name, tubes, connector meshes)`` of a ``[network]`` design (its saved state if it is a lock file), or None."""
    if source is None:
        return None
    from ctubes.design.network import is_network_design, load_network_design

    if not is_network_design(str(source)):
        return None
    from ctubes.network.problem import NetworkState, initial_state, network_tubes
    from ctubes.runs.network import connector_meshes

    spec = load_network_design(str(source))
    state = NetworkState.from_dict(spec.state) if spec.state is not None else initial_state(spec)
    return spec.name, network_tubes(spec, state), connector_meshes(spec, state)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ctubes.explorer", description="The ctubes design explorer.")
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
