"""Seam chaining: strips that continue across the seam of a closed tube become one flat strip.

When the last cross-section of a closed directrix meets the first with cyclic
shift ``k`` (vertex ``i`` of the last meets vertex ``i + k`` of the first), strip
``s`` continues as strip ``(s + k) mod N``. The strips then form the cycles of
that permutation: ``gcd(k, N)`` chains of ``N / gcd(k, N)`` strips each, e.g. the
optimized 240-degree trefoil of Fig. 1 is a single strip that goes round three times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctubes.core.metrics import closure_report
from ctubes.errors import InvalidInputError

__all__ = ["Chain", "chain_rulings", "seam_chains", "seam_cycles"]


@dataclass(frozen=True)
class Chain:
    """3D strips laid end to end.

    Attributes
    ----------
    strips : tuple of int
        Strip indices in order along the chain.
    loop : bool
        The chain's end ruling is glued to its start ruling (a closed band).
    """

    strips: tuple
    loop: bool = False


def seam_cycles(num_strips: int, shift: int, closed_generatrix: bool = True) -> list[Chain]:
    """Chains of a closed tube whose end meets its start with cyclic ``shift``.

    Parameters
    ----------
    num_strips : int
        N for a closed generatrix, N - 1 for an open one.
    shift : int
        The ``k`` of :func:`ctubes.core.metrics.closure_exact`.
    closed_generatrix : bool
        An open generatrix only closes up with ``shift = 0``.

    Returns
    -------
    list of Chain
        Every one a loop; each starts at its smallest strip index.

    Examples
    --------
    >>> [c.strips for c in seam_cycles(3, 2)]
    [(0, 2, 1)]
    >>> [c.strips for c in seam_cycles(4, 2)]
    [(0, 2), (1, 3)]
    >>> [c.strips for c in seam_cycles(3, 0)]
    [(0,), (1,), (2,)]
    """
    if num_strips < 1:
        raise InvalidInputError(f"num_strips: expected >= 1, received {num_strips}")
    if not closed_generatrix and shift % (num_strips + 1) != 0:
        raise InvalidInputError(f"shift: an open generatrix only closes with shift 0, received {shift}")
    N = num_strips if closed_generatrix else num_strips + 1
    seen = np.zeros(num_strips, dtype=bool)
    chains = []
    for start in range(num_strips):
        if seen[start]:
            continue
        cycle, s = [], start
        while not seen[s]:
            seen[s] = True
            cycle.append(s)
            s = (s + shift) % N
        chains.append(Chain(tuple(cycle), loop=True))
    return chains


def seam_chains(tube, enabled: bool = True, tolerance: float = 1e-3) -> tuple[list[Chain], int | None, float | None]:
    """Chains of a tube's strips.

    Parameters
    ----------
    tube : ctubes.Tube
    enabled : bool
        False keeps every strip on its own.
    tolerance : float
        Largest :func:`ctubes.core.metrics.closure_error` (relative) at which the ends count as matching.

    Returns
    -------
    chains : list of Chain
    shift : int or None
        The cyclic shift used, None when the strips were not chained.
    closure_error : float or None
        None for an open directrix.
    """
    S = tube.num_strips
    error = None
    if tube.closed_directrix:
        report = closure_report(tube.vertices)
        k, error = int(report["best_shift"]), float(report["closure_error"])
        if enabled and error <= tolerance and (tube.closed_generatrix or k == 0):
            return seam_cycles(S, k, tube.closed_generatrix), k, error
    return [Chain((s,), False) for s in range(S)], None, error


def chain_rulings(strips: np.ndarray, chain: Chain) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The quads of a chain in order.

    Parameters
    ----------
    strips : (S, M, 2, 3) float array
        See :func:`ctubes.core.metrics.strips`.
    chain : Chain

    Returns
    -------
    near, far : (Q, 2, 3) float arrays
        Rulings of each quad, ``Q = len(chain.strips) * (M - 1)``.
    quad_strip, quad_j : (Q,) int arrays
        3D strip and directrix index ``j`` of each quad (quad ``j`` runs from ruling ``j`` to ``j + 1``).
    """
    idx = np.asarray(chain.strips, dtype=int)
    M = strips.shape[1]
    near = strips[idx, :-1].reshape(-1, 2, 3)
    far = strips[idx, 1:].reshape(-1, 2, 3)
    quad_strip = np.repeat(idx, M - 1)
    quad_j = np.tile(np.arange(M - 1), len(idx))
    return near, far, quad_strip, quad_j
