"""``python -m ctubes.explorer [DESIGN | EXAMPLE] [--host H] [--port P] [--open] [--out DIR]``.

The same as ``ctubes explore``; also ``--snapshot FILE.html`` writes the design's
standalone HTML snapshot and exits.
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
    from ..errors import CTubeError

    try:
        if args.snapshot:
            from .pipeline import build
            from .server import resolve_design
            from .snapshot import write_html

            design, _ = resolve_design(args.design)
            write_html(build(design).tube, args.snapshot, title=design.name)
            print(f"wrote {args.snapshot}")
            return 0
        from .server import serve

        serve(args.design, host=args.host, port=args.port, open_browser=args.open, out_dir=args.out)
    except CTubeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ctubes.explorer", description="The ctubes design explorer.")
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
