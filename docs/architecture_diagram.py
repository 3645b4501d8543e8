"""Draw docs/images/architecture.svg: the package's layers, from the list the architecture test enforces.

    python docs/architecture_diagram.py

The layers come from ``LAYERS`` in ``tests/test_architecture.py`` and each box lists the modules found in the
package today, so the picture cannot drift from the code (``tests/test_architecture.py`` checks that it is
current).
"""

from __future__ import annotations

import html
import runpy
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "images" / "architecture.svg"

JOBS = {
    "base": "errors, named tolerances, JAX set-up, input checks, BLAS threads, old import paths",
    "core": "curves, spline, generatrix, Algorithm 1, M-tubes, metrics, faces, tubes, unrolling",
    "io": "atomic writes, OBJ/PLY, .3dm (Rhino), .glb (glTF)",
    "viz": "PNG renders without OpenGL, standalone 3D snapshots, palette",
    "variants": "smooth C-tubes (App. B), cone-nets (App. C/D), rigid folding (Fig. 19), line networks (Fig. 20)",
    "optimize": "objective terms, symmetry, Problem, L-BFGS-B driver, stages, checkpoints",
    "network": "tube networks with rigid connectors (Fig. 21)",
    "fabrication": "unrolled parts, tabs, labels, segments, nesting, SVG/DXF/PDF, supports",
    "design": "schema, TOML loader, typed Design, lock files, docs, gallery",
    "runs": "the run loop of every kind, outputs, report.html, sweeps",
    "explorer": "the browser explorer (viser): panels, scene, workers",
    "app": "the ctubes command; the package root re-exports the public API",
}


def layer_modules(test) -> list[tuple[str, list[str]]]:
    mods = sorted(test.modules())
    out = []
    for name, prefixes in test.LAYERS:
        found = []
        for m in mods:
            if test.layer_of(m) == [n for n, _ in test.LAYERS].index(name) and m not in test.COMPAT:
                parts = m.split(".")
                if name not in ("base", "app") and m in prefixes:
                    continue  # the folder itself: named in the box's title
                short = "ctubes (the package root)" if m == "ctubes" else parts[-1]
                if short not in found and not short.startswith("__"):
                    found.append(short)
        out.append((name, found))
    return out


def svg(layers) -> str:
    width, box_h, gap, left = 980, 72, 14, 20
    rows = list(reversed(layers))  # the top layer first
    height = len(rows) * (box_h + gap) + 40
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'viewBox="0 0 {width} {height}" font-family="DejaVu Sans, Arial, sans-serif">',
             '<rect width="100%" height="100%" fill="white"/>',
             f'<text x="{left}" y="22" font-size="14" fill="#333">ctubes: each layer imports only from '
             'itself and the layers below it (checked by tests/test_architecture.py)</text>']
    hue = [205, 190, 175, 160, 145, 120, 95, 60, 35, 15, 330, 285]
    for i, (name, mods) in enumerate(rows):
        y = 36 + i * (box_h + gap)
        h = hue[(len(rows) - 1 - i) % len(hue)]
        parts.append(f'<rect x="{left}" y="{y}" width="{width - 2 * left}" height="{box_h}" rx="8" '
                     f'fill="hsl({h},55%,92%)" stroke="hsl({h},40%,55%)"/>')
        title = name if name in ("base", "app") else f"{name}/"
        parts.append(f'<text x="{left + 12}" y="{y + 22}" font-size="15" font-weight="bold" fill="#222">'
                     f'{html.escape(title)}</text>')
        parts.append(f'<text x="{left + 130}" y="{y + 22}" font-size="12" fill="#333">'
                     f'{html.escape(JOBS.get(name, ""))}</text>')
        lines, line = [], ""
        for m in mods:
            if len(line) + len(m) + 2 > 118:
                lines.append(line + ",")
                line = ""
            line = f"{line}, {m}" if line else m
        lines.append(line)
        for k, text in enumerate(lines[:2]):
            parts.append(f'<text x="{left + 130}" y="{y + 42 + 16 * k}" font-size="11" fill="#555" '
                         f'font-family="DejaVu Sans Mono, monospace">{html.escape(text)}</text>')
        if i + 1 < len(rows):
            x, y0 = width - left - 40, y + box_h
            parts.append(f'<polygon points="{x - 6},{y0 + 2} {x + 6},{y0 + 2} {x},{y0 + gap - 2}" fill="#888"/>')
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def render() -> str:
    test = runpy.run_path(str(ROOT / "tests" / "test_architecture.py"))

    class T:  # the functions and tables of the test module, as attributes
        pass

    for k, v in test.items():
        setattr(T, k, staticmethod(v) if callable(v) else v)
    return svg(layer_modules(T))


if __name__ == "__main__":
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(render())
    print(f"wrote {OUT}")
