"""Generate ``docs/design-files.md`` from the schema: ``python -m ctubes.design.docs [--check] [PATH]``.

``--check`` exits with status 1 when the file on disk differs from what the schema
gives (the test suite runs it so the documentation cannot drift).
"""

from __future__ import annotations

import sys
from pathlib import Path

from ctubes.core.curves import CURVES
from ctubes.design import gallery
from ctubes.design.schema import LIMITS, REQUIRED, SCHEMA, walk
from ctubes.design.statuses import STATUSES

__all__ = ["COMMANDS", "DEFAULT_PATH", "main", "render"]

DEFAULT_PATH = Path(__file__).resolve().parents[3] / "docs" / "design-files.md"


def _default_text(key) -> str:
    if key.default is REQUIRED:
        return "**required**"
    if key.kind in ("table", "tables") or key.default is None:
        return ""
    d = key.default
    if isinstance(d, bool):
        return f"`{str(d).lower()}`"
    if isinstance(d, str):
        return f'`"{d}"`' if d else '`""`'
    if isinstance(d, list | tuple):
        return "`[" + ", ".join(f'"{x}"' if isinstance(x, str) else f"{x:g}" for x in d) + "]`"
    if isinstance(d, dict):
        return "`{}`"
    if isinstance(d, float):
        return f"`{d:g}`"
    return f"`{d}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _terms_section() -> list[str]:
    try:
        from ctubes.optimize import TERMS
    except ImportError:
        return []
    lines = ["## Objective terms", "",
             "`stages.terms[].name` is one of these; `args` takes the listed arguments. `gluing_edges` (eq. (8)) "
             "is always added.", ""]
    for name, info in TERMS.items():
        lines.append(f"### `{name}` ({info.equation})")
        lines.append("")
        lines.append(info.summary[:1].upper() + info.summary[1:] + ".")
        lines.append("")
        if info.args:
            lines.append("| argument | type | default | required | meaning |")
            lines.append("|---|---|---|---|---|")
            for arg, a in info.args.items():
                default = "" if a.default is None else f"`{a.default}`"
                lines.append(f"| `{arg}` | {_cell(a.type)} | {_cell(default)} | {'yes' if a.required else 'no'} "
                             f"| {_cell(a.doc)} |")
            lines.append("")
    return lines


COMMANDS = """
## Commands and outputs

| command | what it does |
|---|---|
| `ctubes run [DESIGN \\| NAME] [--out DIR]` | validate, optimize every stage, write the outputs (default: \
`trefoil-lamp` into `./ctubes-out/<name>/`) |
| `ctubes run ... --resume` | continue an interrupted run from `progress.json` and the stage checkpoint |
| `ctubes run ... --max-iterations N` | cap every stage (quick looks) |
| `ctubes check [DESIGN]` | validate and print what `run` would do (initial defect angle, closure, stages) |
| `ctubes export RUN_DIR [--set fabrication.KEY=VALUE ...]` | rebuild the tube from `design.lock.toml` and \
write the files again, no optimization |
| `ctubes examples [NAME] [--write FILE]` | list the built-in designs, print one, or copy it out |
| `ctubes explore [DESIGN \\| NAME] [--port P] [--open] [--out DIR]` | the interactive explorer in the \
browser (local server on 127.0.0.1; Save writes this format) |
| `ctubes explore DESIGN --snapshot FILE.html` | a standalone HTML page that shows the tube \
in 3D without a server |

`run`, `check` and `export` take `--set KEY.PATH=VALUE` (TOML value); all take `--quiet` and `--json` (a summary on
stdout). Exit codes: 0 ok, 2 bad input (invalid design, unreadable file, degenerate construction), 3 optimization
failed (the last good state is kept in `design.lock.toml`), 130 interrupted (resumable), 74 the run folder could
not be written (read-only, a file, a full disk, or another run holds it; the earlier run in it is kept).

The run folder holds `tube.obj` (one group per strip, and the directrix), `render.png` and `render_initial.png`
(one colour per strip), `history.png` (objective terms per iteration, log scale), `strips_flat.obj`, `strips.svg`,
`strips.dxf`, `strips.pdf`, `strips.png`, `supports.obj` (as `fabrication.formats` selects), `result.json`
(stages with variables, terms, iterations, evaluations, times and status; objective, closure error, defect angle,
quad non-planarity, gluing-edge length, self-intersections, strips, segments, sheets, files),
`design.lock.toml` (the design with its final variables in `[state]`: `ctubes run` on it starts from them) and a
self-contained `report.html` (with an interactive 3D view of the tube). Every file is written atomically; two
runs of a design give the same files (only the times in `result.json` and `report.html` differ).
"""


def _limits_section() -> list[str]:
    from ctubes.design.load import MAX_FILE_BYTES, MAX_SIZE_MM
    from ctubes.design.preflight import MAX_COORDINATE

    L = LIMITS
    return [
        "## Limits", "",
        "Checked when the design is read, before anything is allocated or computed; a value past a limit is "
        "refused with exit code 2, naming the key.", "",
        "| what | limit |", "|---|---|",
        f"| design file | a regular UTF-8 file (not a pipe or a device, no NUL bytes, no UTF-16), at most "
        f"{MAX_FILE_BYTES:,} bytes, nested at most a few hundred levels |",
        f"| `directrix.K`, `symmetry.order` | at most {L['K']} |",
        f"| `directrix.M`, `smooth.M`, `folding.lobes` | at most {L['M']} |",
        f"| `generatrix.sides`, `network.connector.sides` | at most {L['sides']} |",
        f"| `stages[].max_iterations`, `network.stages[].max_iterations` | at most {L['max_iterations']} |",
        f"| `smooth.samples` | at most {L['smooth_samples']} |",
        f"| `folding.steps`, `folding.frames`, `folding.size` | at most {L['folding_steps']}, "
        f"{L['folding_frames']}, {L['image_pixels']} pixels a side |",
        f"| `network.K`, `network.M` | at most {L['network_K']}, {L['network_M']} |",
        "| numbers | finite (no `nan`, `inf`), integers that fit a float |",
        f"| initial directrix | coordinates at most {MAX_COORDINATE:g} (after `directrix.scale`) |",
        f"| `units.target_length`, `units.tube_radius`, sheet size | at most {MAX_SIZE_MM / 1000:g} m |",
        "| `fabrication.kerf`, `fabrication.spacing` | under a quarter of the sheet's short side |",
        "| `fabrication.hole_spacing` | at least `hole_diameter` and 0.5 mm |",
        "| `fabrication.*_color` | `#rrggbb` or `#rgb` |",
        "| `directrix.file`, `surface` `mesh` | a regular file (not a folder, a pipe or a device) |",
        "| strips.png | at most 16 million pixels (the resolution is lowered for large sheets) |",
        "",
        "Also refused before any work: a symmetry the declared curve does not have (more than 2 % of its "
        "bounding-box diagonal off; `ctubes check` prints the step it found and the distance), a rotational "
        "symmetry on an open directrix, an initial tube with a strip of zero width (an apex value of 0, two "
        "equal profile points), and stage arguments the optimizer would reject (indices out of range, a "
        "target of the wrong shape, a negative `l_min`, a stage freeing only `theta`/`scale`).",
        "",
    ]


def _statuses_section() -> list[str]:
    lines = ["## Statuses and exit codes", "",
             "`result.json`, the summary and `--json` give the run's `status`, the worst of its stages' and of what "
             "writing the outputs found; the exit code of `ctubes run` and `ctubes export` follows from it. Exit 0 "
             "means every requested file was written: read `status` to know whether the optimization converged.",
             "", "| status | exit code | meaning |", "|---|---|---|"]
    for name, (code, meaning) in STATUSES.items():
        lines.append(f"| `{name}` | {code} | {_cell(meaning)} |")
    lines.append("")
    return lines


def render() -> str:
    """The Markdown text of ``docs/design-files.md``."""
    lines = [
        "# Design files",
        "",
        "<!-- Generated by `python -m ctubes.design.docs` from src/ctubes/design/schema.py; do not edit. -->",
        "",
        "A design is a TOML file: the directrix, the generatrix, symmetry, the physical size, optimization stages "
        "and fabrication options. `ctubes check FILE` validates it (an unknown key, a wrong type, a missing "
        "argument or an impossible value is reported with the file, the key path and what was expected); "
        "`ctubes run FILE` runs it. `ctubes examples NAME --write FILE` copies a built-in design to start from.",
        "",
        "Key paths below use `[]` for arrays of tables (`[[stages]]`, `[[stages.terms]]`). Angles are in degrees. "
        "Any key can be changed from the command line with `--set KEY.PATH=VALUE` "
        "(e.g. `--set stages.0.max_iterations=50`).",
        "",
        "```toml",
        "[directrix]",
        'curve = "trefoil"',
        "K = 18",
        "M = 199",
        "",
        "[generatrix]",
        "sides = 3",
        "circumradius = 0.3",
        "",
        "[[stages]]",
        'variables = ["control_points"]',
        "[[stages.terms]]",
        'name = "target_fit"',
        "[[stages.terms]]",
        'name = "closure"',
        "weight = 100.0",
        "```",
        "",
    ]
    lines.extend(COMMANDS.strip("\n").splitlines())
    lines.append("")
    lines.extend(_statuses_section())
    lines.extend(_limits_section())
    for top in SCHEMA.children:
        lines.append(f"## `[{'[' + top.name + ']' if top.kind == 'tables' else top.name}]`")
        lines.append("")
        lines.append(_cell(top.doc) + (" **Required.**" if top.required else ""))
        lines.append("")
        sub = [(p, k) for p, k in walk(top, top.name + ("[]" if top.kind == "tables" else ""))]
        if sub:
            lines.append("| key | type | default | meaning |")
            lines.append("|---|---|---|---|")
            for path, key in sub:
                lines.append(f"| `{path}` | {_cell(key.type_text())} | {_cell(_default_text(key))} | "
                             f"{_cell(key.doc)} |")
            lines.append("")
    lines.append("## Built-in curves")
    lines.append("")
    lines.append("| `directrix.curve` | closed | `directrix.params` (defaults) |")
    lines.append("|---|---|---|")
    for name, spec in CURVES.items():
        params = ", ".join(f"`{k} = {v}`" for k, v in spec.defaults.items()) or "none"
        lines.append(f"| `{name}` | {'yes' if spec.closed else 'no'} | {params} |")
    lines.append("")
    lines.append("## Built-in designs")
    lines.append("")
    lines.append("`ctubes run NAME` runs one; `ctubes examples NAME --write FILE` copies it out to start from.")
    lines.append("")
    lines.append("| name | figure and title |")
    lines.append("|---|---|")
    for name in gallery.names():
        mark = " (default)" if name == gallery.DEFAULT else ""
        lines.append(f"| `{name}`{mark} | {_cell(gallery.summary(name))} |")
    lines.append("")
    lines.extend(_network_section())
    lines.extend(_terms_section())
    return "\n".join(lines).rstrip("\n") + "\n"


def _network_section() -> list[str]:
    """The ``[network]`` format (Fig. 21): the example of the network loader's docstring, then every key of
    :data:`ctubes.design.schema.NETWORK_SCHEMA`."""
    from ctubes.design import network as network_design
    from ctubes.design.schema import NETWORK_SCHEMA

    doc = network_design.__doc__
    body = doc[doc.index("    [network]"):doc.index("Every key is described")].rstrip()
    lines = ["## Tube networks: `[network]`", "",
             "A design with a top-level `[network]` table (instead of `[directrix]`) is a network of C-tubes "
             "between rigid, identical connectors (Fig. 21). `ctubes run`, `check`, `export` and `--resume` take it "
             "like any design; the run folder also holds `connectors.obj` and the mismatch at every joint in "
             "`result.json`. `--resume` continues the stage that was interrupted from its checkpoint.", "",
             "```toml", *[line[4:] for line in body.splitlines()], "```", "",
             "| key | type | default | meaning |", "|---|---|---|---|"]
    for path, key in walk(NETWORK_SCHEMA):
        if path == "design" or path.startswith("design."):
            continue  # as in every design file, above
        lines.append(f"| `{path}` | {_cell(key.type_text())} | {_cell(_default_text(key))} | {_cell(key.doc)} |")
    lines.append("")
    return lines


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    check = "--check" in args
    args = [a for a in args if a != "--check"]
    path = Path(args[0]) if args else DEFAULT_PATH
    text = render()
    if check:
        current = path.read_text(encoding="utf-8") if path.is_file() else ""
        if current != text:
            print(f"{path} is out of date: run `python -m ctubes.design.docs`", file=sys.stderr)
            return 1
        return 0
    from ctubes.io.atomic import atomic_write_text
    atomic_write_text(path, text)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
