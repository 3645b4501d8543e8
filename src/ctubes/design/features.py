"""Cross-key rules of a design's feature tables ([cone_net], [folding], [smooth], [second_directrix])."""

from __future__ import annotations

__all__ = ["check", "is_line_network"]


def check(doc: dict, problems: list) -> None:
    """Cross-key rules of the feature tables; append ``(key_path, message)`` to ``problems``."""
    c = doc.get("cone_net")
    if c is not None:
        A = c["apices"]
        # rows may mix real points [x, y, z] and homogeneous ones [x, y, z, w]
        if not (isinstance(A, list) and len(A) >= 2 and all(isinstance(r, list) and len(r) in (3, 4)
                                                               and all(not isinstance(v, list) for v in r)
                                                               for r in A)):
            problems.append(("cone_net.apices", "expected N >= 2 rows, each a point [x, y, z] or a homogeneous "
                             "point [x, y, z, w] (w = 0 at infinity)"))
        elif len(c["lengths"]) != len(A):
            problems.append(("cone_net.lengths", f"expected {len(A)} values (one per apex), got "
                             f"{len(c['lengths'])}"))
        elif any(v == 0 for v in c["lengths"]):
            problems.append(("cone_net.lengths", "expected non-zero values: a vertex on the directrix gives a "
                             "degenerate support strip"))
        if doc["generatrix"]["kind"] == "line_network":
            problems.append(("cone_net", "not available with generatrix.kind = 'line_network'"))
    s = doc.get("second_directrix")
    if s is not None and len(s["offset"]) != 3:
        problems.append(("second_directrix.offset", f"expected [x, y, z], got {s['offset']!r}"))
    f = doc.get("folding")
    if f is not None:
        if len(f["size"]) != 2 or min(f["size"]) < 16:
            problems.append(("folding.size", f"expected [width, height] of at least 16 pixels, got {f['size']!r}"))
        if (doc["directrix"]["M"] - 1) % f["lobes"]:
            problems.append(("folding.lobes", f"directrix.M - 1 = {doc['directrix']['M'] - 1} edges do not "
                             f"split into {f['lobes']} equal lobes"))
        if f["end"] >= 1.0:
            problems.append(("folding.end", f"expected a fold parameter below 1 (the designed state), got "
                             f"{f['end']:g}"))
    if doc["generatrix"]["kind"] == "line_network":
        for key in ("smooth", "second_directrix", "folding"):
            if doc.get(key) is not None:
                problems.append((key, "not available with generatrix.kind = 'line_network'"))


def is_line_network(design) -> bool:
    """Whether the design's generatrix is a line network (Fig. 20)."""
    return design.doc["generatrix"]["kind"] == "line_network"
