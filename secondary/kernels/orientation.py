"""Which tets a deformation turns inside out, in one compiled pass over the positions.

``det F = det D(x) / det D(x_ref)`` for the edge matrices ``D`` of a tet, so the sign of
``det F`` needs neither the shape gradients nor ``F`` itself: the count of
:func:`secondary.elastic.inverted_elements` at a fraction of its cost (the reduced fast
path counts inverted elements with it; :mod:`secondary.subspace.fast_frames`).
"""

from __future__ import annotations

from numba import njit

import numpy as np

__all__ = ["inverted_mask"]


@njit(cache=True)
def _det_edges(x, T, e):
    a, b, c, d = T[e, 0], T[e, 1], T[e, 2], T[e, 3]
    u0, u1, u2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
    v0, v1, v2 = x[c, 0] - x[a, 0], x[c, 1] - x[a, 1], x[c, 2] - x[a, 2]
    w0, w1, w2 = x[d, 0] - x[a, 0], x[d, 1] - x[a, 1], x[d, 2] - x[a, 2]
    return u0 * (v1 * w2 - v2 * w1) - v0 * (u1 * w2 - u2 * w1) + w0 * (u1 * v2 - u2 * v1)


@njit(cache=True)
def inverted_mask(x, T, x_ref, min_volume6):
    """(t,) bool: ``det F <= 0`` for each tet at positions ``x`` (n, 3), ``F`` measured
    from ``x_ref`` (n, 3); a tet whose ``|det D(x_ref)|`` is at most ``min_volume6[e]``
    (flattened by the reference: no shape to measure from) is never marked. With the
    rest shape as ``x_ref`` and ``min_volume6 = 0`` this is ``det D(x) <= 0``."""
    t = T.shape[0]
    out = np.zeros(t, dtype=np.bool_)
    for e in range(t):
        dr = _det_edges(x_ref, T, e)
        if not abs(dr) > min_volume6[e]:
            continue
        d = _det_edges(x, T, e)
        out[e] = d * dr <= 0.0  # NaN: False, as numpy's det
    return out
