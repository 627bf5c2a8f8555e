"""The bounds a comparison is judged by: ``compare --tol`` and ``compare --report``'s
``--ratio``, refused unless they are finite numbers in range (a NaN bound makes every
``deviation > tol`` false, so every comparison would pass)."""

from __future__ import annotations

import math

from ..errors import InputError

__all__ = ["check_tolerance", "check_ratio"]


def _finite(value, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"expected a number, got {value!r}", key=key)
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"expected a finite number, got {value:g}", key=key)
    return value


def check_tolerance(tol, key: str = "--tol") -> float | None:
    """``tol`` (stage units) as a float, or None when not given.

    Raises
    ------
    InputError
        Not a number, NaN, infinite or negative (naming ``key``).
    """
    if tol is None:
        return None
    tol = _finite(tol, key)
    if tol < 0:
        raise InputError(f"a tolerance is a distance: it must be 0 or more, got {tol:g}",
                         key=key)
    return tol


def check_ratio(ratio, key: str = "--ratio") -> float:
    """``ratio`` as a float: how much larger B's figures may be than A's.

    Raises
    ------
    InputError
        Not a number, NaN, infinite or below 1 (naming ``key``).
    """
    ratio = _finite(ratio, key)
    if ratio < 1.0:
        raise InputError(f"the ratio must be at least 1 (B at most that many times A), got "
                         f"{ratio:g}", key=key)
    return ratio
