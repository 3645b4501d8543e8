"""Validation at the public boundary: convert, check shape, refuse NaN and inf."""

from __future__ import annotations

import numpy as np

from ctubes.errors import InvalidInputError


def _shape_str(spec) -> str:
    return "(" + ", ".join(str(s) for s in spec) + ("," if len(spec) == 1 else "") + ")"


def as_float_array(name: str, value, shape: tuple, *, min_sizes: dict[int, int] | None = None) -> np.ndarray:
    """Return ``value`` as a float64 array checked against ``shape``.

    ``shape`` holds ints (exact sizes) and strings (named free sizes, e.g. ``"M"``).
    ``min_sizes`` maps an axis to its smallest admissible size.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name}: expected a float array of shape {_shape_str(shape)}, "
                                f"could not convert ({exc})") from None
    ok = arr.ndim == len(shape) and all(
        isinstance(s, str) or arr.shape[k] == s for k, s in enumerate(shape))
    if not ok:
        raise InvalidInputError(f"{name}: expected shape {_shape_str(shape)}, received {arr.shape}")
    for axis, smallest in (min_sizes or {}).items():
        if arr.shape[axis] < smallest:
            raise InvalidInputError(f"{name}: axis {axis} ({shape[axis]}) must have at least {smallest} "
                                    f"entries, received shape {arr.shape}")
    check_finite(name, arr)
    return arr


def check_finite(name: str, arr: np.ndarray) -> None:
    """Raise :class:`InvalidInputError` naming the first non-finite entry of ``arr``."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(k) for k in np.argwhere(bad)[0])
        raise InvalidInputError(f"{name}: entry {idx} is {arr[idx]}; every value must be finite")
