"""Comparison of results with golden JSON kept beside the tests."""

from __future__ import annotations

import math


def assert_close(a, b, path: str = "", rel_tol: float = 1e-5, abs_tol: float = 1e-10, rel_tol_by_prefix=None):
    """Assert nested dicts/lists ``a`` (computed) and ``b`` (golden) agree; floats to ``rel_tol``/``abs_tol``.

    ``rel_tol_by_prefix`` maps a key-path prefix (e.g. ``".smooth."``) to its own relative tolerance.
    """
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            assert_close(a[k], b[k], f"{path}.{k}", rel_tol, abs_tol, rel_tol_by_prefix)
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for n, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_close(x, y, f"{path}[{n}]", rel_tol, abs_tol, rel_tol_by_prefix)
    elif isinstance(a, float) and isinstance(b, float):
        rtol = next((t for p, t in (rel_tol_by_prefix or {}).items() if path.startswith(p)), rel_tol)
        assert math.isclose(a, b, rel_tol=rtol, abs_tol=abs_tol), f"{path}: {a} != golden {b}"
    else:
        assert a == b, f"{path}: {a!r} != golden {b!r}"
