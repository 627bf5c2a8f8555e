"""Compiled element loops of a tet mesh: deformation gradients, energies, forces and
element Hessians in one pass per element (what :class:`secondary.ElasticEnergy` sums).

Every loop runs over blocks of ``BLOCK`` elements (scratch allocated per block); each
element writes only its own slot, and the sums over elements are left to the caller,
taken in element order: the results do not depend on the thread count. The three loops
of a solve (``energies``, ``energies_forces``, ``element_hessians``) have a serial and a
``prange`` version, two compiled functions: one thread (the default) runs, and compiles,
only the serial one (a parallel loop costs several times as long to compile).

Shapes: ``x`` (n, 3) positions, ``T`` (t, 4) vertex indices, ``G`` (t, 4, 3) shape
gradients (``F = sum_a x_a G_a^T``), ``vol`` (t,) weights (rest volumes, 0 for elements
with no energy), ``p1, p2`` (t,) material parameters (:mod:`.densities`), ``code`` the
material.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .selection import kernel_threads

from .arap_blocks import arap_block, arap_exact_polar
from .densities import (ARAP, COROTATED, STABLE_NEOHOOKEAN, density_energy, density_hessian,
                        density_stress, needs_svd, rotation_energy, rotation_stress)
from .snh_blocks import snh_exact_block
from .svd3 import cofactor3x3, det3x3, polar_newton, rotation_rv3, svd_rv3

__all__ = ["deformation_gradients", "svd_batch", "energies", "energies_forces", "step_cubics",
           "element_hessians", "scatter_sum", "batch_energy", "batch_stress", "batch_hessian"]

#: elements per parallel block
BLOCK = 256


@njit(cache=True)
def _F(x, T, G, e, F):
    ok = True
    for i in range(3):
        for j in range(3):
            s = 0.0
            for a in range(4):
                s += x[T[e, a], i] * G[e, a, j]
            F[i, j] = s
            if not math.isfinite(s):
                ok = False
    return ok


@njit(cache=True)
def deformation_gradients(x, T, G):
    """(t, 3, 3) deformation gradients."""
    t = T.shape[0]
    out = np.empty((t, 3, 3))
    for b in range((t + BLOCK - 1) // BLOCK):
        for e in range(b * BLOCK, min(t, (b + 1) * BLOCK)):
            _F(x, T, G, e, out[e])
    return out


@njit(cache=True)
def svd_batch(F):
    """Rotation-variant SVD of (t, 3, 3): (U, S, Vt)."""
    t = F.shape[0]
    U = np.empty((t, 3, 3))
    S = np.empty((t, 3))
    Vt = np.empty((t, 3, 3))
    for b in range((t + BLOCK - 1) // BLOCK):
        A = np.empty((3, 3))
        V = np.empty((3, 3))
        for e in range(b * BLOCK, min(t, (b + 1) * BLOCK)):
            svd_rv3(F[e], U[e], S[e], Vt[e], A, V)
    return U, S, Vt


@njit(cache=True)
def _energies_block(x, T, G, vol, code, p1, p2, out, b):
    t = T.shape[0]
    svd = needs_svd(code, False, False)
    rot = code == ARAP or code == COROTATED
    R = np.empty((3, 3))
    F = np.empty((3, 3))
    U = np.empty((3, 3))
    S = np.zeros(3)
    Vt = np.empty((3, 3))
    A = np.empty((3, 3))
    V = np.empty((3, 3))
    for e in range(b * BLOCK, min(t, (b + 1) * BLOCK)):
        if not _F(x, T, G, e, F):
            out[e] = np.nan
            continue
        if rot:
            rotation_rv3(F, R, U, S, Vt, A, V)
            out[e] = vol[e] * rotation_energy(code, p1[e], p2[e], F, R)
            continue
        if svd:
            svd_rv3(F, U, S, Vt, A, V)
        out[e] = vol[e] * density_energy(code, p1[e], p2[e], F, S)


@njit(cache=True)
def _energies_serial(x, T, G, vol, code, p1, p2):
    out = np.empty(T.shape[0])
    for b in range((T.shape[0] + BLOCK - 1) // BLOCK):
        _energies_block(x, T, G, vol, code, p1, p2, out, b)
    return out


@njit(cache=True, parallel=True)
def _energies_parallel(x, T, G, vol, code, p1, p2):
    out = np.empty(T.shape[0])
    for b in prange((T.shape[0] + BLOCK - 1) // BLOCK):
        _energies_block(x, T, G, vol, code, p1, p2, out, b)
    return out


def energies(x, T, G, vol, code, p1, p2):
    """(t,) element energies ``vol_e psi(F_e)`` (NaN where F is not finite)."""
    run = _energies_serial if kernel_threads() == 1 else _energies_parallel
    return run(x, T, G, vol, code, p1, p2)


@njit(cache=True)
def _energies_forces_block(x, T, G, vol, code, p1, p2, E, f, b):
    t = T.shape[0]
    svd = needs_svd(code, False, False)
    rot = code == ARAP or code == COROTATED
    R = np.empty((3, 3))
    F = np.empty((3, 3))
    U = np.zeros((3, 3))
    S = np.zeros(3)
    Vt = np.zeros((3, 3))
    A = np.empty((3, 3))
    V = np.empty((3, 3))
    P = np.empty((3, 3))
    C = np.empty((3, 3))
    for e in range(b * BLOCK, min(t, (b + 1) * BLOCK)):
        if not _F(x, T, G, e, F):
            E[e] = np.nan
            f[e, :] = np.nan
            continue
        if rot:
            rotation_rv3(F, R, U, S, Vt, A, V)
            E[e] = vol[e] * rotation_energy(code, p1[e], p2[e], F, R)
            rotation_stress(code, p1[e], p2[e], F, R, P, C)
        else:
            if svd:
                svd_rv3(F, U, S, Vt, A, V)
            E[e] = vol[e] * density_energy(code, p1[e], p2[e], F, S)
            density_stress(code, p1[e], p2[e], F, U, Vt, P, C)
        for a in range(4):
            for i in range(3):
                s = 0.0
                for j in range(3):
                    s += P[i, j] * G[e, a, j]
                f[e, 3 * a + i] = s * vol[e]


@njit(cache=True)
def _energies_forces_serial(x, T, G, vol, code, p1, p2):
    t = T.shape[0]
    E = np.empty(t)
    f = np.empty((t, 12))
    for b in range((t + BLOCK - 1) // BLOCK):
        _energies_forces_block(x, T, G, vol, code, p1, p2, E, f, b)
    return E, f


@njit(cache=True, parallel=True)
def _energies_forces_parallel(x, T, G, vol, code, p1, p2):
    t = T.shape[0]
    E = np.empty(t)
    f = np.empty((t, 12))
    for b in prange((t + BLOCK - 1) // BLOCK):
        _energies_forces_block(x, T, G, vol, code, p1, p2, E, f, b)
    return E, f


def energies_forces(x, T, G, vol, code, p1, p2):
    """Element energies (t,) and gradients ``dE_e/dx_e`` (t, 12), ordered ``3 a + i``,
    from one SVD per element."""
    run = _energies_forces_serial if kernel_threads() == 1 else _energies_forces_parallel
    return run(x, T, G, vol, code, p1, p2)


@njit(cache=True)
def _hessians_block(x, T, G, vol, code, p1, p2, project, K, b):
    t = T.shape[0]
    svd = needs_svd(code, True, project)
    F = np.empty((3, 3))
    U = np.zeros((3, 3))
    S = np.zeros(3)
    Vt = np.zeros((3, 3))
    A3 = np.empty((3, 3))
    V = np.empty((3, 3))
    H = np.empty((9, 9))
    Ab = np.empty((3, 3))
    tw = np.empty(3)
    fl = np.empty(3)
    M = np.empty((9, 9))
    N = np.empty((9, 9))
    C = np.empty((3, 3))
    HG = np.empty((9, 12))
    W = np.empty((3, 12))
    gg = np.empty((4, 4))
    vg = np.empty((3, 4))
    va = np.empty((4, 3))
    for e in range(b * BLOCK, min(t, (b + 1) * BLOCK)):
        if not _F(x, T, G, e, F):
            K[e, :, :] = np.nan
            continue
        if code == STABLE_NEOHOOKEAN and not project:
            snh_exact_block(F, G, e, p1[e], p2[e], vol[e], C, va, K)
            continue
        if code == ARAP and not project and polar_newton(F, A3) and \
                arap_exact_polar(F, A3, G, e, p1[e], vol[e], W, gg, V, K):
            continue
        if svd:
            svd_rv3(F, U, S, Vt, A3, V)
        if code == ARAP:
            arap_block(U, S, Vt, G, e, p1[e], vol[e], project, W, gg, vg, K)
            continue
        density_hessian(code, p1[e], p2[e], F, U, S, Vt, project, H, Ab, tw, fl, M, N, C)
        # HG[(i, j), (b, k)] = sum_l H[(i, j), (k, l)] G[b, l]
        for m in range(9):
            for bb in range(4):
                for k in range(3):
                    HG[m, 3 * bb + k] = (H[m, 3 * k] * G[e, bb, 0]
                                         + H[m, 3 * k + 1] * G[e, bb, 1]
                                         + H[m, 3 * k + 2] * G[e, bb, 2])
        w = vol[e]
        # the upper triangle, mirrored: exactly symmetric (H is)
        for a in range(4):
            for i in range(3):
                m = 3 * a + i
                for n in range(m, 12):
                    K[e, m, n] = w * (G[e, a, 0] * HG[3 * i, n]
                                      + G[e, a, 1] * HG[3 * i + 1, n]
                                      + G[e, a, 2] * HG[3 * i + 2, n])
        for m in range(12):
            for n in range(m + 1, 12):
                K[e, n, m] = K[e, m, n]


@njit(cache=True)
def _hessians_serial(x, T, G, vol, code, p1, p2, project):
    K = np.empty((T.shape[0], 12, 12))
    for b in range((T.shape[0] + BLOCK - 1) // BLOCK):
        _hessians_block(x, T, G, vol, code, p1, p2, project, K, b)
    return K


@njit(cache=True, parallel=True)
def _hessians_parallel(x, T, G, vol, code, p1, p2, project):
    K = np.empty((T.shape[0], 12, 12))
    for b in prange((T.shape[0] + BLOCK - 1) // BLOCK):
        _hessians_block(x, T, G, vol, code, p1, p2, project, K, b)
    return K


def element_hessians(x, T, G, vol, code, p1, p2, project):
    """(t, 12, 12) element Hessians ``vol_e sum_jl G_aj H_(ij),(kl) G_bl``, each
    PSD-projected if ``project``."""
    run = _hessians_serial if kernel_threads() == 1 else _hessians_parallel
    return run(x, T, G, vol, code, p1, p2, bool(project))


@njit(cache=True)
def scatter_sum(positions, values, n):
    """(n,) sums ``out[positions[k]] += values[k]`` in ascending ``k``, from zeros: the
    sums, term by term, of the assembler's sparse product (the same bits; on the fish's
    21,708 element Hessians 4 ms against its 8)."""
    out = np.zeros(n)
    for k in range(positions.shape[0]):
        out[positions[k]] += values[k]
    return out


@njit(cache=True)
def step_cubics(x, dx, T, G, flat, eta):
    """The inversion-free step's cubics ``det(F + a dF) - eta det F = c3 a^3 + c2 a^2 + c1
    a + c0`` of the elements with ``det F > 0`` (and not ``flat``) that can reach the
    threshold within ``a <= 1`` (``c0 + min(0, c1) + min(0, c2) + min(0, c3) <= 0``):
    ``(index (k,), coefficients (k, 4) as (c3, c2, c1, c0))``, and whether any element has
    ``det F > 0`` at all. ``x`` and ``dx`` (n, 3)."""
    t = T.shape[0]
    F = np.empty((3, 3))
    D = np.empty((3, 3))
    C = np.empty((3, 3))
    idx = np.empty(t, dtype=np.int64)
    co = np.empty((t, 4))
    k = 0
    any_ok = False
    for e in range(t):
        if flat[e]:
            continue
        okf = _F(x, T, G, e, F)
        okd = _F(dx, T, G, e, D)
        det0 = det3x3(F)
        if not (det0 > 0.0) or not okf:
            continue
        any_ok = True
        if not okd:
            continue
        c3 = det3x3(D)
        cofactor3x3(F, C)
        c1 = 0.0
        for i in range(3):
            for j in range(3):
                c1 += C[i, j] * D[i, j]
        cofactor3x3(D, C)
        c2 = 0.0
        for i in range(3):
            for j in range(3):
                c2 += C[i, j] * F[i, j]
        c0 = (1.0 - eta) * det0
        if c0 + min(0.0, c1) + min(0.0, c2) + min(0.0, c3) <= 0.0:
            idx[k] = e
            co[k, 0], co[k, 1], co[k, 2], co[k, 3] = c3, c2, c1, c0
            k += 1
    return idx[:k].copy(), co[:k].copy(), any_ok


@njit(cache=True)
def batch_energy(F, code, p1, p2):
    """psi (t,) of deformation gradients (t, 3, 3)."""
    t = F.shape[0]
    out = np.empty(t)
    svd = needs_svd(code, False, False)
    for b in range((t + BLOCK - 1) // BLOCK):
        U = np.empty((3, 3))
        S = np.zeros(3)
        Vt = np.empty((3, 3))
        A = np.empty((3, 3))
        V = np.empty((3, 3))
        for e in range(b * BLOCK, min(t, (b + 1) * BLOCK)):
            if svd:
                svd_rv3(F[e], U, S, Vt, A, V)
            out[e] = density_energy(code, p1[e], p2[e], F[e], S)
    return out


@njit(cache=True)
def batch_stress(F, code, p1, p2):
    """P = dpsi/dF (t, 3, 3)."""
    t = F.shape[0]
    out = np.empty((t, 3, 3))
    svd = needs_svd(code, False, False)
    for b in range((t + BLOCK - 1) // BLOCK):
        U = np.zeros((3, 3))
        S = np.zeros(3)
        Vt = np.zeros((3, 3))
        A = np.empty((3, 3))
        V = np.empty((3, 3))
        C = np.empty((3, 3))
        for e in range(b * BLOCK, min(t, (b + 1) * BLOCK)):
            if svd:
                svd_rv3(F[e], U, S, Vt, A, V)
            density_stress(code, p1[e], p2[e], F[e], U, Vt, out[e], C)
    return out


@njit(cache=True)
def batch_hessian(F, code, p1, p2, project):
    """d2psi/dvec(F)^2 (t, 9, 9), row-major vec, PSD-projected if ``project``."""
    t = F.shape[0]
    out = np.empty((t, 9, 9))
    svd = needs_svd(code, True, project)
    for b in range((t + BLOCK - 1) // BLOCK):
        U = np.zeros((3, 3))
        S = np.zeros(3)
        Vt = np.zeros((3, 3))
        A3 = np.empty((3, 3))
        V = np.empty((3, 3))
        Ab = np.empty((3, 3))
        tw = np.empty(3)
        fl = np.empty(3)
        M = np.empty((9, 9))
        N = np.empty((9, 9))
        C = np.empty((3, 3))
        for e in range(b * BLOCK, min(t, (b + 1) * BLOCK)):
            if svd:
                svd_rv3(F[e], U, S, Vt, A3, V)
            density_hessian(code, p1[e], p2[e], F[e], U, S, Vt, project, out[e], Ab, tw,
                            fl, M, N, C)
    return out


@njit(cache=True)
def above_floor(K, floor, margin):
    """(t,) bool: whether each symmetric ``K[e]`` (t, k, k) has every eigenvalue above
    ``floor[e] + margin * |floor[e]|`` (a Cholesky factorisation of ``K[e]`` minus that
    shift succeeds). The elements for which it is False are the only ones the "mass"
    projection can change, so only they need an eigendecomposition."""
    t, k = K.shape[0], K.shape[1]
    out = np.empty(t, dtype=np.bool_)
    L = np.empty((k, k))
    for e in range(t):
        shift = floor[e] + margin * abs(floor[e])
        ok = True
        for j in range(k):
            s = K[e, j, j] - shift
            for m in range(j):
                s -= L[j, m] * L[j, m]
            if not s > 0.0:  # NaN too
                ok = False
                break
            d = math.sqrt(s)
            L[j, j] = d
            for i in range(j + 1, k):
                r = K[e, i, j]
                for m in range(j):
                    r -= L[i, m] * L[j, m]
                L[i, j] = r / d
        out[e] = ok
    return out
