"""Secondary motion made visible: the preview's points with their secondary motion
scaled by a stated factor.

On a 1.8 m character centimetres of secondary motion are invisible at preview size. With
a factor ``k`` the preview draws ``primary + k * secondary``, the secondary motion being
the cache's points less the same points of its primary (its input, or the cache drawn
beside it): ``P + (k - 1) (P - B)``. Only the picture changes; the cache is read, never
written. The heat map still measures the real secondary motion.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.errors import InputError

__all__ = ["check_factor", "exaggerated", "factor_text"]


def check_factor(factor) -> float:
    """The exaggeration factor as a float: finite and positive (1: the real motion)."""
    try:
        k = float(factor)
    except (TypeError, ValueError):
        raise InputError(f"must be a number, got {factor!r}", key="--exaggerate") from None
    if not (math.isfinite(k) and k > 0):
        raise InputError(f"must be a finite number above 0 (1 draws the motion as it is), "
                         f"got {factor!r}", key="--exaggerate")
    return k


def factor_text(factor: float) -> str:
    """What the frame says of it: ``"secondary x5"`` (nothing for 1)."""
    return "" if factor == 1.0 else f"secondary x{factor:g}"


def exaggerated(P: np.ndarray, B: np.ndarray, pairs, factor: float) -> np.ndarray:
    """The points to draw: ``P + (factor - 1) (P - B)`` on the prims both have.

    Parameters
    ----------
    P : (F, n, 3) float
        The cache's points (stage units).
    B : (F, m, 3) float
        Its primary: the points of the input or of the cache beside it.
    pairs : list of (slice, slice)
        `pipeline.preview.heat.heat_pairs` of the two.
    factor : float

    Returns
    -------
    (F, n, 3) float
        A new array (`P` is not modified); `P` itself for a factor of 1.
    """
    if factor == 1.0:
        return P
    out = np.array(P, dtype=np.float64, copy=True)
    for a, b in pairs:
        out[:, a] += (factor - 1.0) * (P[:, a] - B[:, b])
    return out
