"""The stable neo-Hookean's exact 12x12 element Hessian in closed form, without the 9x9
matrix of the general path (:func:`secondary.kernels.tets.element_hessians` calls it).

With ``H = mu I + lam vec(C) vec(C)^T + c d2J/dF2`` (``C`` the cofactor of ``F``,
``c = lam (J - 1) - mu``; :func:`secondary.kernels.densities.density_hessian`) and
``F = sum_a x_a G_a^T``, the block of vertices ``a, b`` of ``w sum_jl G_aj H G_bl`` is

    w ( mu (G_a . G_b) I_3  +  lam v_a v_b^T  +  c [F (G_a x G_b)]_x^T )

with ``v_a = C G_a`` and ``[u]_x`` the cross-product matrix (``d2J/dF_ij dF_kl =
eps_ikm eps_jln F_mn``, so its sum over ``j, l`` is ``eps_ikm (F (G_a x G_b))_m``): about
a fifth of the general path's multiplications. docs/kernels.md has the derivation.
"""

from __future__ import annotations

from numba import njit

from .svd3 import cofactor3x3, det3x3

__all__ = ["snh_exact_block"]


@njit(cache=True, inline="always")
def _put(K, e, i, j, value):
    """A symmetric pair of entries (the same bits in both)."""
    K[e, i, j] = value
    K[e, j, i] = value


@njit(cache=True)
def snh_exact_block(F, G, e, mu, lam, w, C, v, K):
    """Element ``e``'s exact Hessian into ``K[e]`` (12, 12); ``C`` (3, 3) and ``v``
    (4, 3) are scratch."""
    cofactor3x3(F, C)
    c = lam * (det3x3(F) - 1.0) - mu
    for a in range(4):
        for i in range(3):
            v[a, i] = C[i, 0] * G[e, a, 0] + C[i, 1] * G[e, a, 1] + C[i, 2] * G[e, a, 2]
    for a in range(4):
        ga0, ga1, ga2 = G[e, a, 0], G[e, a, 1], G[e, a, 2]
        la0, la1, la2 = lam * v[a, 0], lam * v[a, 1], lam * v[a, 2]
        for b in range(a, 4):
            gb0, gb1, gb2 = G[e, b, 0], G[e, b, 1], G[e, b, 2]
            vb0, vb1, vb2 = v[b, 0], v[b, 1], v[b, 2]
            m = mu * (ga0 * gb0 + ga1 * gb1 + ga2 * gb2)
            n0 = ga1 * gb2 - ga2 * gb1
            n1 = ga2 * gb0 - ga0 * gb2
            n2 = ga0 * gb1 - ga1 * gb0
            u0 = c * (F[0, 0] * n0 + F[0, 1] * n1 + F[0, 2] * n2)
            u1 = c * (F[1, 0] * n0 + F[1, 1] * n1 + F[1, 2] * n2)
            u2 = c * (F[2, 0] * n0 + F[2, 1] * n1 + F[2, 2] * n2)
            r, q = 3 * a, 3 * b
            _put(K, e, r, q, w * (la0 * vb0 + m))
            _put(K, e, r, q + 1, w * (la0 * vb1 + u2))
            _put(K, e, r, q + 2, w * (la0 * vb2 - u1))
            _put(K, e, r + 1, q, w * (la1 * vb0 - u2))
            _put(K, e, r + 1, q + 1, w * (la1 * vb1 + m))
            _put(K, e, r + 1, q + 2, w * (la1 * vb2 + u0))
            _put(K, e, r + 2, q, w * (la2 * vb0 + u1))
            _put(K, e, r + 2, q + 1, w * (la2 * vb1 - u0))
            _put(K, e, r + 2, q + 2, w * (la2 * vb2 + m))
