"""The built-in gallery: design files shipped in ``ctubes/examples/``, one per paper figure.

>>> names()[0] == DEFAULT
True
>>> "Fig." in summary(DEFAULT)
True
"""

from __future__ import annotations

import tomllib
from functools import cache
from pathlib import Path

__all__ = ["DEFAULT", "EXAMPLES_DIR", "names", "ORDER", "path", "summary", "text"]

EXAMPLES_DIR = Path(__file__).resolve().parent.parent / "examples"

DEFAULT = "trefoil-lamp"

# Paper order; files not listed here follow alphabetically.
ORDER = (
    "trefoil-lamp", "knotted-lamp", "fig9-1-chamfer-closure", "fig9-2-integer-closure", "fig9-3-plane-normals",
    "fig9-4-normals-apex", "fig10-planar", "fig10-nonplanar", "fig11-scaling", "fig12-rmf", "fig12-ctube",
    "fig14-klein-bottle", "fig15-rocking-chair", "fig16-bridge-repulsion", "fig16-bridge-tangency",
    "fig17-minimal-surface", "fig18-supports", "fig19-accordion", "fig20-hollow-beam", "fig21-network",
    "smooth-trefoil", "double-cone-net",
)


def names() -> list[str]:
    """Names of the built-in designs, default first, then in the paper's figure order."""
    found = {p.stem for p in EXAMPLES_DIR.glob("*.toml")}
    ordered = [n for n in ORDER if n in found]
    return ordered + sorted(found - set(ordered))


def path(name: str) -> Path:
    return EXAMPLES_DIR / f"{name}.toml"


def text(name: str) -> str:
    return path(name).read_text(encoding="utf-8")


@cache
def _header(name: str) -> dict:
    try:
        return tomllib.loads(text(name)).get("design", {})
    except (OSError, tomllib.TOMLDecodeError):
        return {}


def summary(name: str) -> str:
    """One line: the figure and the design's title."""
    head = _header(name)
    fig = head.get("figure", "")
    title = head.get("title", "")
    return f"Fig. {fig}: {title}" if fig else title
