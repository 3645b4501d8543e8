"""Exceptions raised at the public boundary.

Every error is a :class:`ValueError` subclass, so ``except ValueError`` keeps
working for callers that do not care which one it is.
"""

from __future__ import annotations

__all__ = [
    "CTubeError", "DegenerateConstructionError", "DesignError", "FeatureUnavailableError", "InvalidInputError",
    "SheetTooSmallError", "TubeNetworkDesignError",
]


class CTubeError(ValueError):
    """Base class of the errors raised by ctubes for bad input."""


class InvalidInputError(CTubeError):
    """An array has the wrong shape, or holds NaN or inf."""


class TubeNetworkDesignError(InvalidInputError):
    """The design is a network of tubes (a ``[network]`` table); the explorer edits one tube at a time."""


class FeatureUnavailableError(CTubeError):
    """A package the explorer hands work to (optimize, design, fabrication) is not installed yet."""


class SheetTooSmallError(CTubeError):
    """A single quad of a strip does not fit on the sheet."""


class DegenerateConstructionError(CTubeError):
    """The construction of Algorithm 1 is undefined for this input.

    Attributes
    ----------
    j : int or None
        Directrix index (construction step) where it happens.
    i : int or None
        Generatrix (gluing-curve) index where it happens.
    reason : str
        What is degenerate.
    """

    def __init__(self, reason: str, j: int | None = None, i: int | None = None):
        self.j = j
        self.i = i
        self.reason = reason
        where = []
        if j is not None:
            where.append(f"directrix index j={j}")
        if i is not None:
            where.append(f"generatrix index i={i}")
        prefix = f"at {', '.join(where)}: " if where else ""
        super().__init__(prefix + reason)


class DesignError(CTubeError):
    """A design file is invalid.

    Attributes
    ----------
    source : str
        The file (or example name) that was read.
    problems : list of (key_path, message)
        Every problem found, in file order.
    """

    def __init__(self, source: str, problems: list[tuple[str, str]]):
        self.source = source
        self.problems = list(problems)
        lines = [f"{source}: {path}: {msg}" if path else f"{source}: {msg}" for path, msg in self.problems]
        super().__init__("\n".join(lines))
