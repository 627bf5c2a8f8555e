"""Which tets a deformation turns inside out, in one compiled pass over the positions;
and the shape gradients that measure strain from a reference shape (the rig's).

``det F = det D(x) / det D(x_ref)`` for the edge matrices ``D`` of a tet, so the sign of
``det F`` needs neither the shape gradients nor ``F`` itself: the count of
:func:`secondary.elastic.inverted_elements` at a fraction of its cost (the reduced fast
path counts inverted elements with it; :mod:`secondary.subspace.fast_frames`).
"""

from __future__ import annotations

from numba import njit

import numpy as np

__all__ = ["inverted_mask", "reference_gradients"]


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


@njit(cache=True)
def reference_gradients(P, T, G_rest, min_volume6):
    """(G (t, 4, 3), ok (t,) bool) of :func:`secondary.elastic.reference_gradients` in
    one pass, its arithmetic term for term: row ``k`` of ``D_r^-1`` is ``(e_k+1 x
    e_k+2) / det`` with ``e_k`` the edges from vertex 0 at ``P`` (n, 3); elements whose
    ``|det|`` is at most ``min_volume6[e]`` keep their rows of ``G_rest``."""
    t = T.shape[0]
    G = G_rest.copy()
    ok = np.zeros(t, dtype=np.bool_)
    E = np.empty((3, 3))
    C = np.empty((3, 3))
    for e in range(t):
        a = T[e, 0]
        for k in range(3):
            v = T[e, k + 1]
            for j in range(3):
                E[k, j] = P[v, j] - P[a, j]
        for k in range(3):
            p, q = (k + 1) % 3, (k + 2) % 3
            C[k, 0] = E[p, 1] * E[q, 2] - E[p, 2] * E[q, 1]
            C[k, 1] = E[p, 2] * E[q, 0] - E[p, 0] * E[q, 2]
            C[k, 2] = E[p, 0] * E[q, 1] - E[p, 1] * E[q, 0]
        det = E[0, 0] * C[0, 0] + E[0, 1] * C[0, 1] + E[0, 2] * C[0, 2]
        if not abs(det) > min_volume6[e]:
            continue
        ok[e] = True
        for j in range(3):
            r0, r1, r2 = C[0, j] / det, C[1, j] / det, C[2, j] / det
            G[e, 1, j], G[e, 2, j], G[e, 3, j] = r0, r1, r2
            G[e, 0, j] = -(r0 + r1 + r2)
    return G, ok
