"""Block conjugate gradients: one preconditioned CG per column, sharing the products."""

from __future__ import annotations

import logging

import numpy as np

__all__ = ["block_cg"]

log = logging.getLogger(__name__)


def block_cg(A, B, X0, rtol: float = 1e-9, maxiter: int = 5000) -> np.ndarray:
    """Jacobi-preconditioned conjugate gradients on all columns of ``A X = B`` at once.

    Each column runs its own CG recurrence (its own step lengths ``alpha`` and ``beta``);
    the columns only share the sparse products ``A @ P``, one per iteration for all of
    them. A column whose curvature ``p^T A p`` or residual ``r^T z`` reaches zero stops
    moving. The loop ends when every column's residual is at most ``rtol`` times its
    right-hand side (or after ``maxiter`` iterations, with a warning).

    A direct factorisation of a 3D Laplacian fills in badly (minutes at 100k vertices);
    CG on a voxel lattice takes a few hundred iterations. scipy's ``cg`` solves one
    right-hand side at a time with its own stopping rule, so it would not give these
    numbers, which the bundled shots depend on.

    Parameters
    ----------
    A : (n, n) scipy.sparse matrix
        Symmetric positive definite, with a positive diagonal.
    B : (n, m) float
        Right-hand sides.
    X0 : (n, m) float
        Initial guesses.
    rtol : float
        Relative residual ``|b - A x| / |b|`` per column.
    maxiter : int

    Returns
    -------
    X : (n, m) float
    """
    dinv = 1.0 / A.diagonal()
    X = np.array(X0, dtype=np.float64, copy=True)
    R = B - A @ X
    Z = dinv[:, None] * R
    P = Z.copy()
    rz = np.einsum("ij,ij->j", R, Z)
    bnorm = np.maximum(np.linalg.norm(B, axis=0), 1e-300)
    for _ in range(maxiter):
        if np.all(np.linalg.norm(R, axis=0) <= rtol * bnorm):
            break
        AP = A @ P
        pap = np.einsum("ij,ij->j", P, AP)
        alpha = np.divide(rz, pap, out=np.zeros_like(rz), where=pap > 0)
        X += alpha * P
        R -= alpha * AP
        Z = dinv[:, None] * R
        rz_new = np.einsum("ij,ij->j", R, Z)
        beta = np.divide(rz_new, rz, out=np.zeros_like(rz), where=rz > 0)
        P = Z + beta * P
        rz = rz_new
    else:
        log.warning("weight extension: CG stopped after %d iterations", maxiter)
    return X
