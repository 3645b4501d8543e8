"""A stage of an optimization: free variables, frozen entries, terms, symmetry and stopping rules."""

from __future__ import annotations

from dataclasses import dataclass, field

from ctubes.errors import InvalidInputError
from ctubes.optimize.symmetry import Symmetry
from ctubes.optimize.terms import Term

VARIABLES = ("control_points", "plane_normals", "apex", "theta", "scale")


def _freeze_item(stage: str, name: str, item):
    try:
        if isinstance(item, list | tuple):
            if not item:
                raise ValueError
            return [int(i) for i in item]
        if int(item) != item:
            raise ValueError
        return int(item)
    except (TypeError, ValueError):
        raise InvalidInputError(f"stage {stage!r}: freeze.{name} entries are row indices or [row, component] "
                                f"lists, received {item!r}") from None


@dataclass
class Stage:
    """One run of Algorithm 2.

    Attributes
    ----------
    name : str
    variables : list of str
        Free variables, a subset of ``control_points, plane_normals, apex, theta, scale``.
    freeze : dict
        Entries kept fixed per variable: a full-array row index (e.g. ``{"control_points": [0, -1]}``)
        or one entry of a row as ``[row, component]`` (``[j, i, k]`` for ``(M, N, 3)`` normals).
        With a symmetry a frozen row freezes its fundamental-piece source row.
    terms : list of Term
        ``gluing_edges`` (eq. (8)) is added with weight 1 when absent.
    symmetry : Symmetry or None
    max_iterations : int
    gtol : float
        Stop when the largest gradient component is below this.
    ftol : float
        Stop when the relative reduction of the objective is below this.

    Examples
    --------
    >>> s = Stage("fig9-1", ["control_points"], terms=[Term("target_fit"), Term("closure", 100.0)])
    >>> [t.name for t in s.all_terms()]
    ['target_fit', 'closure', 'gluing_edges']
    >>> Stage.from_dict(s.to_dict()) == s
    True
    """

    name: str = "stage"
    variables: list = field(default_factory=lambda: ["control_points"])
    freeze: dict = field(default_factory=dict)
    terms: list = field(default_factory=list)
    symmetry: Symmetry | None = None
    max_iterations: int = 1000
    gtol: float = 1e-5
    ftol: float = 1e-10

    def __post_init__(self):
        self.variables = list(self.variables)
        bad = [v for v in self.variables if v not in VARIABLES]
        if bad:
            raise InvalidInputError(f"stage {self.name!r}: unknown variable(s) {bad}; "
                                    f"expected some of {list(VARIABLES)}")
        if not self.variables:
            raise InvalidInputError(f"stage {self.name!r}: no free variables")
        if len(set(self.variables)) != len(self.variables):
            raise InvalidInputError(f"stage {self.name!r}: variables listed twice: {self.variables}")
        self.freeze = {k: [_freeze_item(self.name, k, i) for i in v] for k, v in dict(self.freeze or {}).items()}
        bad = [k for k in self.freeze if k not in VARIABLES]
        if bad:
            raise InvalidInputError(f"stage {self.name!r}: freeze names unknown variable(s) {bad}")
        self.terms = [t if isinstance(t, Term) else Term.from_dict(t) for t in self.terms]
        if isinstance(self.symmetry, dict):
            self.symmetry = Symmetry.from_dict(self.symmetry)
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 0:
            raise InvalidInputError(f"stage {self.name!r}: max_iterations must be an integer >= 0, "
                                    f"received {self.max_iterations!r}")
        self.max_iterations = int(self.max_iterations)
        for name in ("gtol", "ftol"):
            v = float(getattr(self, name))
            if not v >= 0:
                raise InvalidInputError(f"stage {self.name!r}: {name} must be >= 0, received {v!r}")
            setattr(self, name, v)

    def all_terms(self) -> list[Term]:
        """The stage's terms with ``gluing_edges`` added when absent."""
        terms = list(self.terms)
        if not any(t.name == "gluing_edges" for t in terms):
            terms.append(Term("gluing_edges", 1.0))
        return terms

    def to_dict(self) -> dict:
        return {"name": self.name, "variables": list(self.variables), "freeze": dict(self.freeze),
                "terms": [t.to_dict() for t in self.terms],
                "symmetry": None if self.symmetry is None else self.symmetry.to_dict(),
                "max_iterations": self.max_iterations, "gtol": self.gtol, "ftol": self.ftol}

    @classmethod
    def from_dict(cls, data: dict) -> Stage:
        return cls(**data)
