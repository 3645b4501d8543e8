"""A stage of an optimization: free variables, frozen entries, terms, symmetry and stopping rules.

One stage type serves every kind of problem: ``kind = "tube"`` (a single C-tube, :class:`ctubes.optimize.Problem`)
or ``kind = "network"`` (a tube network of Fig. 21, :class:`ctubes.network.NetworkProblem`). The kind fixes which
variables and terms a stage may name.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ctubes.errors import InvalidInputError
from ctubes.optimize.symmetry import Symmetry
from ctubes.optimize.terms import Term

__all__ = ["NETWORK_TERMS", "NETWORK_VARIABLES", "VARIABLES", "NetworkTerm", "Stage"]

VARIABLES = ("control_points", "plane_normals", "apex", "theta", "scale")
#: Variables of a tube network: interior spline points, interior plane normals, connector centres and rotations.
NETWORK_VARIABLES = ("control_points", "plane_normals", "positions", "rotations")
#: Terms of a tube network, each the mean over its tubes (see :mod:`ctubes.network.problem`).
NETWORK_TERMS = ("target_fit", "end_match", "gluing_edges", "normal_smoothness", "arm_tangency")
_KIND_VARIABLES = {"tube": VARIABLES, "network": NETWORK_VARIABLES}


class NetworkTerm(Term):
    """A weighted term of a tube network's objective (no arguments: the network problem evaluates it).

    >>> NetworkTerm("end_match", 100.0).to_dict()
    {'name': 'end_match', 'weight': 100.0, 'args': {}}
    """

    def __post_init__(self):
        if self.name not in NETWORK_TERMS:
            raise InvalidInputError(f"term: unknown network term {self.name!r}; expected one of {list(NETWORK_TERMS)}")
        try:
            self.weight = float(self.weight)
        except (TypeError, ValueError):
            raise InvalidInputError(f"term {self.name!r}: weight must be a number, received {self.weight!r}") from None
        if not (self.weight >= 0 and self.weight < float("inf")):
            raise InvalidInputError(f"term {self.name!r}: weight must be finite and >= 0, received {self.weight!r}")
        if self.args:
            raise InvalidInputError(f"term {self.name!r}: network terms take no arguments, received {self.args!r}")
        self.args = {}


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
    kind : {"tube", "network"}
        What the stage optimizes. A network stage's variables are ``control_points, plane_normals,
        positions, rotations`` and its terms :class:`NetworkTerm` (``target_fit``, ``end_match``,
        ``gluing_edges``, ``normal_smoothness``, ``arm_tangency``); it has no freeze and no symmetry.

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
    kind: str = "tube"

    def __post_init__(self):
        if self.kind not in _KIND_VARIABLES:
            raise InvalidInputError(f"stage {self.name!r}: kind must be one of {list(_KIND_VARIABLES)}, "
                                    f"received {self.kind!r}")
        known = _KIND_VARIABLES[self.kind]
        self.variables = list(self.variables)
        bad = [v for v in self.variables if v not in known]
        if bad:
            raise InvalidInputError(f"stage {self.name!r}: unknown variable(s) {bad}; "
                                    f"expected some of {list(known)}")
        if not self.variables:
            raise InvalidInputError(f"stage {self.name!r}: no free variables")
        if len(set(self.variables)) != len(self.variables):
            raise InvalidInputError(f"stage {self.name!r}: variables listed twice: {self.variables}")
        self.freeze = {k: [_freeze_item(self.name, k, i) for i in v] for k, v in dict(self.freeze or {}).items()}
        bad = [k for k in self.freeze if k not in known]
        if bad:
            raise InvalidInputError(f"stage {self.name!r}: freeze names unknown variable(s) {bad}")
        term_type = NetworkTerm if self.kind == "network" else Term
        self.terms = [t if isinstance(t, term_type) else term_type.from_dict(t) for t in self.terms]
        if self.kind == "network" and (self.freeze or self.symmetry is not None):
            raise InvalidInputError(f"stage {self.name!r}: a network stage has no freeze and no symmetry")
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
            terms.append((NetworkTerm if self.kind == "network" else Term)("gluing_edges", 1.0))
        return terms

    def weights(self) -> dict:
        """Weight of every term of :meth:`all_terms` by name."""
        return {t.name: t.weight for t in self.all_terms()}

    def to_dict(self) -> dict:
        data = {"name": self.name, "variables": list(self.variables), "freeze": dict(self.freeze),
                "terms": [t.to_dict() for t in self.terms],
                "symmetry": None if self.symmetry is None else self.symmetry.to_dict(),
                "max_iterations": self.max_iterations, "gtol": self.gtol, "ftol": self.ftol}
        if self.kind != "tube":  # a tube stage's dict (and its checkpoints) stay as before the kinds
            data["kind"] = self.kind
        return data

    @classmethod
    def from_dict(cls, data: dict) -> Stage:
        return cls(**data)
