"""Validation of material parameters and inputs, and blockwise evaluation over elements."""

from __future__ import annotations

import numpy as np

from ..tolerances import ELEMENT_BLOCK

__all__ = ["as_parameter", "per_element", "check_F", "chunked"]


def as_parameter(value, name: str, nonnegative: bool):
    """A validated stiffness parameter: a float or a read-only (t,) float array."""
    arr = np.array(value, dtype=float)
    if arr.ndim > 1:
        raise ValueError(
            f"{name} must be a float or a (t,) array of per-element values, got shape "
            f"{arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if nonnegative and not np.all(arr >= 0):
        raise ValueError(f"{name} must be >= 0 (a stiffness in Pa), got {value!r}")
    if arr.ndim == 0:
        return float(arr)
    arr.setflags(write=False)
    return arr


def per_element(value, t: int, name: str) -> np.ndarray:
    """The parameter as a (t,) array, checking a per-element array has length t."""
    if isinstance(value, np.ndarray) and value.shape != (t,):
        raise ValueError(
            f"{name} has {value.shape[0]} per-element values but F has {t} elements"
        )
    return np.broadcast_to(value, (t,))


def check_F(F) -> np.ndarray:
    F = np.asarray(F, dtype=float)
    if F.ndim != 3 or F.shape[1:] != (3, 3):
        raise ValueError(f"F must have shape (t, 3, 3), got {F.shape}")
    return F




def chunked(func, out, *arrays):
    """Evaluate ``func`` on consecutive blocks of elements, writing into ``out``.

    A loop over blocks of ``ELEMENT_BLOCK`` elements, not over elements: ``func`` is vectorised.

    Parameters
    ----------
    func : callable
        ``func(*blocks) -> (b, ...)`` for blocks of the arrays below.
    out : (t, ...) float
        Preallocated result.
    *arrays : (t, ...) arrays
        Per-element inputs, sliced along their first axis.
    """
    t = out.shape[0]
    for s in range(0, t, ELEMENT_BLOCK):
        e = min(s + ELEMENT_BLOCK, t)
        out[s:e] = func(*(a[s:e] for a in arrays))
    return out
