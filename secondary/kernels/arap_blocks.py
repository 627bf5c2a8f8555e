"""ARAP's 12x12 element Hessians from its eigensystem's structure, without the 9x9 matrix
of the general path (:func:`secondary.kernels.tets.element_hessians` calls them): from
the SVD (:func:`arap_block`, exact or projected) and, for the exact one, from the polar
rotation alone (:func:`arap_exact_polar`). docs/kernels.md has the formulas and timings.
"""

from __future__ import annotations

import math

from numba import njit

from ..tolerances import PAIR_SUM_FLOOR
from .densities import SQRT_HALF, _floored

__all__ = ["arap_block", "arap_exact_polar"]


@njit(cache=True)
def arap_block(U, S, Vt, G, e, mu, w, project, W, gg, vg, K):
    """ARAP's element Hessian ``K[e]`` from its eigensystem without the 9 x 9 matrix.

    ARAP's ``d2psi/dF2`` is ``mu`` on every mode but the three twists ``t_k = (u_i v_j^T
    - u_j v_i^T) / sqrt 2``, where it is ``tw_k = mu (1 - 2 / (s_i + s_j))`` (clamped at 0
    when projecting, as :func:`.densities.density_hessian` does), so

        K = w (mu (G G^T) x I3 + sum_k (tw_k - mu) c_k c_k^T),   c_k[3a + r] = (t_k G_a)_r

    the same matrix as the general path's ``D^T H D`` (to round-off), at a fifth of its
    multiply-adds. ``W`` (3, 12), ``gg`` (4, 4), ``vg`` (3, 4) are scratch."""
    for a in range(4):
        for bb in range(a, 4):
            gg[a, bb] = G[e, a, 0] * G[e, bb, 0] + G[e, a, 1] * G[e, bb, 1] + G[e, a, 2] * G[e, bb, 2]
        for i in range(3):
            vg[i, a] = Vt[i, 0] * G[e, a, 0] + Vt[i, 1] * G[e, a, 1] + Vt[i, 2] * G[e, a, 2]
    c0 = c1 = c2 = 0.0
    for k in range(3):
        i = (k + 1) % 3
        j = (k + 2) % 3
        ps = S[i] + S[j]
        if project:
            tw = mu * (1.0 - 2.0 / max(ps, 2.0))
        else:
            tw = mu * (1.0 - 2.0 / _floored(ps, PAIR_SUM_FLOOR))
        c = tw - mu
        if k == 0:
            c0 = c
        elif k == 1:
            c1 = c
        else:
            c2 = c
        for a in range(4):
            for r in range(3):
                W[k, 3 * a + r] = (U[r, i] * vg[j, a] - U[r, j] * vg[i, a]) * SQRT_HALF
    for m in range(12):
        a = m // 3
        r = m % 3
        for n in range(m, 12):
            bb = n // 3
            s = c0 * W[0, m] * W[0, n] + c1 * W[1, m] * W[1, n] + c2 * W[2, m] * W[2, n]
            if r == n % 3:
                s += mu * gg[a, bb]
            K[e, m, n] = w * s
    for m in range(12):
        for n in range(m + 1, 12):
            K[e, n, m] = K[e, m, n]


@njit(cache=True)
def arap_exact_polar(F, R, G, e, mu, w, L, gg, A, K):
    """ARAP's exact element Hessian ``K[e]`` from the polar rotation ``R`` of ``F``
    (no SVD): the rotation's derivative is ``dR = R [omega]_x`` with ``(tr P - P) omega =
    axial(R^T dF - dF^T R)``, ``P = R^T F``, so

        K = w mu ((G G^T) x I3 - L^T (tr P - P)^-1 L),   L = [[g_a]_x R^T]_a  (3, 12)

    (the twist modes' ``mu (1 - 2 / (s_i + s_j))``, as :func:`arap_block`, to round-off).
    Returns False, ``K[e]`` untouched, where a pair sum ``s_i + s_j`` may be below
    ``PAIR_SUM_FLOOR`` (``tr P - |P|`` bounds the least from below; the caller takes the
    SVD there). ``L`` (3, 12), ``gg`` (4, 4), ``A`` (3, 3) are scratch."""
    p00 = R[0, 0] * F[0, 0] + R[1, 0] * F[1, 0] + R[2, 0] * F[2, 0]
    p11 = R[0, 1] * F[0, 1] + R[1, 1] * F[1, 1] + R[2, 1] * F[2, 1]
    p22 = R[0, 2] * F[0, 2] + R[1, 2] * F[1, 2] + R[2, 2] * F[2, 2]
    p01 = 0.5 * (R[0, 0] * F[0, 1] + R[1, 0] * F[1, 1] + R[2, 0] * F[2, 1]
                 + R[0, 1] * F[0, 0] + R[1, 1] * F[1, 0] + R[2, 1] * F[2, 0])
    p02 = 0.5 * (R[0, 0] * F[0, 2] + R[1, 0] * F[1, 2] + R[2, 0] * F[2, 2]
                 + R[0, 2] * F[0, 0] + R[1, 2] * F[1, 0] + R[2, 2] * F[2, 0])
    p12 = 0.5 * (R[0, 1] * F[0, 2] + R[1, 1] * F[1, 2] + R[2, 1] * F[2, 2]
                 + R[0, 2] * F[0, 1] + R[1, 2] * F[1, 1] + R[2, 2] * F[2, 1])
    tr = p00 + p11 + p22
    norm = math.sqrt(p00 * p00 + p11 * p11 + p22 * p22
                     + 2.0 * (p01 * p01 + p02 * p02 + p12 * p12))
    if not tr - norm >= PAIR_SUM_FLOOR:
        return False
    # (tr P - P)^-1 from its cofactors (symmetric positive definite here)
    m00, m11, m22 = tr - p00, tr - p11, tr - p22
    m01, m02, m12 = -p01, -p02, -p12
    c00 = m11 * m22 - m12 * m12
    c01 = m02 * m12 - m01 * m22
    c02 = m01 * m12 - m02 * m11
    c11 = m00 * m22 - m02 * m02
    c12 = m01 * m02 - m00 * m12
    c22 = m00 * m11 - m01 * m01
    inv = 1.0 / (m00 * c00 + m01 * c01 + m02 * c02)
    A[0, 0], A[1, 1], A[2, 2] = c00 * inv, c11 * inv, c22 * inv
    A[0, 1] = A[1, 0] = c01 * inv
    A[0, 2] = A[2, 0] = c02 * inv
    A[1, 2] = A[2, 1] = c12 * inv
    # L[:, 3a + r] = [g_a]_x R^T e_r, i.e. column r of [g_a]_x R^T: g_a x (row r of R)
    for a in range(4):
        g0, g1, g2 = G[e, a, 0], G[e, a, 1], G[e, a, 2]
        for bb in range(a, 4):
            gg[a, bb] = g0 * G[e, bb, 0] + g1 * G[e, bb, 1] + g2 * G[e, bb, 2]
        for r in range(3):
            r0, r1, r2 = R[r, 0], R[r, 1], R[r, 2]
            L[0, 3 * a + r] = g1 * r2 - g2 * r1
            L[1, 3 * a + r] = g2 * r0 - g0 * r2
            L[2, 3 * a + r] = g0 * r1 - g1 * r0
    wm = w * mu
    for m in range(12):
        a = m // 3
        r = m % 3
        l0, l1, l2 = L[0, m], L[1, m], L[2, m]
        y0 = A[0, 0] * l0 + A[0, 1] * l1 + A[0, 2] * l2
        y1 = A[1, 0] * l0 + A[1, 1] * l1 + A[1, 2] * l2
        y2 = A[2, 0] * l0 + A[2, 1] * l1 + A[2, 2] * l2
        for n in range(m, 12):
            s = -(y0 * L[0, n] + y1 * L[1, n] + y2 * L[2, n])
            if r == n % 3:
                s += gg[a, n // 3]
            K[e, m, n] = wm * s
    for m in range(12):
        for n in range(m + 1, 12):
            K[e, n, m] = K[e, m, n]
    return True
