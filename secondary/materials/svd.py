"""Rotation-variant singular value decomposition of batched 3x3 matrices (``svd_rv``).

``U`` and ``V`` are rotations and an inversion shows up as a negative smallest singular
value, the convention of the analytic eigensystems (Smith, De Goes, Kim 2019).
"""

from __future__ import annotations

import numpy as np

from .determinant import det3
from .jacobi import JACOBI_PAIRS, dot3, jacobi_rotation, jacobi_sweeps, rotate
from .parameters import check_F

__all__ = ["svd_rv"]


def _svd_rv_lapack(F: np.ndarray):
    """Reference rotation-variant SVD through np.linalg.svd (slower, same contract)."""
    U, S, Vt = np.linalg.svd(F)
    fu = np.sign(det3(U))
    fv = np.sign(det3(Vt))
    U[:, :, 2] *= fu[:, None]
    Vt[:, 2, :] *= fv[:, None]
    S[:, 2] *= fu * fv
    return U, S, Vt


def _svd_rv(F: np.ndarray, tol: float = 1e-14, gram_sweeps: int = 3, max_sweeps: int = 12):
    t = F.shape[0]
    if t == 0:
        return np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3, 3))
    scale = np.abs(F).max(axis=(1, 2))
    scale[scale == 0] = 1.0
    # Fc[p, i] = F[:, i, p] / scale: the columns of the scaled F, component-major
    Fc = F.transpose(2, 1, 0) / scale

    # Arrays are component-major, (3, 3, t) or (3, t), so that every operation below is a
    # contiguous vector operation over the elements. W[p] is column p of V.
    W = np.zeros((3, 3, t))
    W[0, 0] = W[1, 1] = W[2, 2] = 1.0

    # 1. A few cheap two-sided Jacobi sweeps on the Gram matrix Fs^T Fs give V roughly.
    G = {(i, j): dot3(Fc[i], Fc[j]) for i in range(3) for j in range(i, 3)}
    jacobi_sweeps(G, W, gram_sweeps)

    # 2. One-sided (Hestenes) Jacobi on the columns of A = Fs V until they are orthogonal
    #    to `tol`: accurate for small singular values, and V stays a product of rotations.
    A = np.empty((3, 3, t))  # A[p] = Fs v_p
    for p in range(3):
        A[p] = Fc[0] * W[p, 0] + Fc[1] * W[p, 1] + Fc[2] * W[p, 2]
    tol2 = tol * tol
    for sweep in range(max_sweeps + 1):
        n2 = (A * A).sum(axis=1)
        excess = [dot3(A[p], A[q]) ** 2 - tol2 * n2[p] * n2[q] for p, q in JACOBI_PAIRS]
        converged = max(e.max() for e in excess) <= 0
        if converged or sweep == max_sweeps:
            break
        for p, q in JACOBI_PAIRS:
            ap, aq = A[p], A[q]
            _, c, s = jacobi_rotation(dot3(ap, ap), dot3(aq, aq), dot3(ap, aq))
            rotate(A, p, q, c, s)
            rotate(W, p, q, c, s)
    bad = None if converged else (excess[0] > 0) | (excess[1] > 0) | (excess[2] > 0)

    # 3. Sort columns by norm, descending. A swap of two columns of both A and V, with one
    #    of them negated, keeps A V^T and det V = +1. Exact 0/1 blends, no np.where.
    for p, q in ((0, 1), (1, 2), (0, 1)):
        m = (n2[q] > n2[p]).astype(float)
        k = 1.0 - m
        for X in (A, W):
            xp = X[p].copy()
            xq = X[q]
            X[p] = m * xq + k * xp
            X[q] = k * xq - m * xp
        np_, nq = n2[p].copy(), n2[q]
        n2[p] = m * nq + k * np_
        n2[q] = m * np_ + k * nq

    # 4. U from the columns: u1, u2 normalised (Gram-Schmidt), u3 = u1 x u2 so det U = +1;
    #    sigma_3 = u3 . a3 then carries the sign of det F.
    s1 = np.sqrt(n2[0])
    ok1 = s1 > np.finfo(float).tiny
    with np.errstate(invalid="ignore", divide="ignore"):
        u1 = A[0] / s1
    if not ok1.all():
        u1[:, ~ok1] = np.array([[1.0], [0.0], [0.0]])
    a2 = A[1] - dot3(u1, A[1]) * u1
    s2 = np.sqrt(dot3(a2, a2))
    ok2 = s2 > 1e-30 * s1
    with np.errstate(invalid="ignore", divide="ignore"):
        u2 = a2 / s2
    if not ok2.all():
        # rank <= 1: any unit vector orthogonal to u1 (u1 x e_x or u1 x e_y, the longer)
        bad2 = ~ok2
        v = u1[:, bad2]
        nb = v.shape[1]
        cx = np.stack([np.zeros(nb), v[2], -v[1]])
        cy = np.stack([-v[2], np.zeros(nb), v[0]])
        cc = np.where(v[0] ** 2 < v[1] ** 2, cx, cy)
        u2[:, bad2] = cc / np.sqrt(dot3(cc, cc))
        s2[bad2] = np.sqrt(n2[1][bad2])
    u3 = np.stack(
        [
            u1[1] * u2[2] - u1[2] * u2[1],
            u1[2] * u2[0] - u1[0] * u2[2],
            u1[0] * u2[1] - u1[1] * u2[0],
        ]
    )
    s3 = dot3(u3, A[2])

    U = np.ascontiguousarray(np.stack([u1, u2, u3]).transpose(2, 1, 0))
    S = np.stack([s1, s2, s3], axis=1) * scale[:, None]
    Vt = np.ascontiguousarray(W.transpose(2, 0, 1))
    if bad is not None:
        U[bad], S[bad], Vt[bad] = _svd_rv_lapack(F[bad])
    return U, S, Vt


def svd_rv(F: np.ndarray):
    """Batched rotation-variant singular value decomposition of 3x3 matrices.

    ``F[e] = U[e] @ diag(S[e]) @ Vt[e]`` with ``det U = det V = +1``. The singular values
    are ordered ``S[:, 0] >= S[:, 1] >= |S[:, 2]|`` (up to rounding) and the sign of
    ``det F`` is carried by the smallest one, so an inverted element has ``S[:, 2] < 0``.

    Computed by a vectorised Jacobi method (a few two-sided sweeps on ``F^T F``, then
    one-sided sweeps on the columns of ``F V`` to full accuracy); elements that do not
    converge in 12 sweeps fall back to ``np.linalg.svd``. Each matrix is scaled by its
    largest entry first, so any finite magnitude is fine.

    Parameters
    ----------
    F : (t, 3, 3) float
        Matrices to decompose (deformation gradients); must be finite.

    Returns
    -------
    U : (t, 3, 3) float
        Left singular vectors as columns, rotations.
    S : (t, 3) float
        Signed singular values, same units as F.
    Vt : (t, 3, 3) float
        Right singular vectors as rows (V transposed), rotations.

    Raises
    ------
    ValueError
        If F does not have shape (t, 3, 3) or has non-finite entries.
    """
    F = check_F(F)
    if not np.all(np.isfinite(F)):
        bad = np.flatnonzero(~np.isfinite(F).all(axis=(1, 2)))
        raise ValueError(
            f"F has non-finite entries in {bad.size} element(s), first at element {bad[0]}"
        )
    return _svd_rv(F)
