"""A material as the compiled kernels see it: a code and two per-element parameters."""

from __future__ import annotations

import numpy as np

from ..materials import ARAP, FixedCorotated, Linear, StableNeoHookean

__all__ = ["kernel_material"]

# the codes of secondary.kernels.densities (kept here so that this module needs no numba)
_CODES = {Linear: 0, ARAP: 1, FixedCorotated: 2, StableNeoHookean: 3}


def kernel_material(material, t: int):
    """``(code, p1, p2)`` with ``p1, p2`` contiguous (t,) float arrays in Pa, or None
    for a material the kernels do not have (a subclass, another energy: it keeps its
    numpy methods)."""
    code = _CODES.get(type(material))
    if code is None:
        return None
    if code == 1:
        a, b = material.k, 0.0
    else:
        a, b = material.mu, material.lam
    # writable copies: numba compiles read-only arrays as another type
    p1 = np.array(np.broadcast_to(np.asarray(a, dtype=float), (t,)), order="C")
    p2 = np.array(np.broadcast_to(np.asarray(b, dtype=float), (t,)), order="C")
    return code, p1, p2
