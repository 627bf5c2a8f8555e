"""Projection of batched symmetric matrices onto the positive semi-definite cone."""

from __future__ import annotations

import numpy as np

from .jacobi import jacobi_sweeps

__all__ = ["project_psd", "project_psd3"]


def project_psd(H: np.ndarray) -> np.ndarray:
    """Batched projection of symmetric matrices onto the positive semi-definite cone.

    Eigen-decomposes each matrix (``np.linalg.eigh``) and clamps negative eigenvalues to
    zero: the nearest PSD matrix in the Frobenius norm.

    Parameters
    ----------
    H : (t, k, k) float
        Symmetric matrices (only the lower triangle is read by ``eigh``).

    Returns
    -------
    (t, k, k) float
        ``Q @ diag(max(w, 0)) @ Q^T``, exactly symmetric, same units as H.
    """
    H = np.asarray(H, dtype=float)
    if H.ndim < 2 or H.shape[-1] != H.shape[-2]:
        raise ValueError(f"H must have shape (t, k, k), got {H.shape}")
    w, Q = np.linalg.eigh(H)
    P = (Q * np.maximum(w, 0.0)[..., None, :]) @ np.swapaxes(Q, -1, -2)
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def project_psd3(A: np.ndarray, tol: float = 1e-15, max_sweeps: int = 10) -> np.ndarray:
    """PSD projection of (t, 3, 3) symmetric blocks.

    Positive definiteness is tested in closed form (leading principal minors) and those
    blocks are returned unchanged. The others are diagonalised by vectorised Jacobi sweeps
    until their off-diagonal part is below ``tol`` times their norm (``np.linalg.eigh``
    for any that do not converge in ``max_sweeps``), and their negative eigenvalues
    clamped to zero.
    """
    a, b, c = A[:, 0, 0], A[:, 0, 1], A[:, 0, 2]
    d, e, f = A[:, 1, 1], A[:, 1, 2], A[:, 2, 2]
    m2 = a * d - b * b
    m3 = a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c)
    pd = (a > 0) & (m2 > 0) & (m3 > 0)
    if pd.all():
        return A
    out = A.copy()
    sub = np.flatnonzero(~pd)
    Ac = A[sub].transpose(1, 2, 0)  # (3, 3, n)
    n = sub.size
    G = {(i, j): Ac[i, j].copy() for i in range(3) for j in range(i, 3)}
    W = np.zeros((3, 3, n))
    W[0, 0] = W[1, 1] = W[2, 2] = 1.0
    norm2 = (Ac * Ac).sum(axis=(0, 1))
    for _ in range(max_sweeps):
        jacobi_sweeps(G, W, 1)
        off2 = G[0, 1] ** 2 + G[0, 2] ** 2 + G[1, 2] ** 2
        converged = off2 <= tol * tol * norm2
        if converged.all():
            break
    w = np.maximum(np.stack([G[0, 0], G[1, 1], G[2, 2]]), 0.0)  # (3, n)
    out[sub] = np.einsum("pn,pin,pjn->nij", w, W, W)
    if not converged.all():
        bad = sub[~converged]
        out[bad] = project_psd(A[bad])
    return out
