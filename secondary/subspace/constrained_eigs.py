"""Lowest generalised eigenpairs of a stiffness against a diagonal mass, on a null space.

Finds the ``k`` smallest ``lambda`` of

    K x = lambda diag(m) x    subject to    Q^T x = 0

(``Q`` orthonormal columns): the solutions of the authors' saddle-point eigenproblem
``[K Q; Q^T 0] [x; l] = lambda [diag(m) 0; 0 0] [x; l]``, and of ``K`` restricted to the
null space of ``Q^T``, all the same thing. In the scaled variable ``y = sqrt(m) x`` the
constrained shift-inverse ``T y = sqrt(m) K_Q^{-1} (sqrt(m) y)`` (``K_Q^{-1} b`` the
solution ``x`` of the KKT system with right-hand side ``(b, 0)``, ``K`` shifted by a
tiny ``sigma diag(m)`` so that it is positive definite) is symmetric positive
semi-definite with eigenvalues ``1 / (lambda + sigma)`` on the constrained space and 0
off it, so Lanczos (ARPACK) on ``T`` finds the wanted pairs directly; small problems
(or all the modes) are solved densely on an explicit null-space basis. The vectors are
``diag(m)``-orthonormal and, after a last projection, satisfy ``Q^T x = 0`` to round-off.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from secondary import make_spd_solver
from secondary.tolerances import MODE_SHIFT

__all__ = ["constrained_lowest_modes", "DENSE_LIMIT"]

#: problems with at most this many unknowns are solved densely
DENSE_LIMIT = 1500


def constrained_lowest_modes(K, m: np.ndarray, Q: np.ndarray, k: int, solver_factory=None):
    """The ``k`` lowest eigenpairs of ``K x = lambda diag(m) x`` with ``Q^T x = 0``.

    Parameters
    ----------
    K : (N, N) sparse, symmetric positive semi-definite
    m : (N,) float, positive
    Q : (N, r) float, orthonormal columns (``r`` may be 0)
    k : int
        Wanted pairs; at most ``N - r`` (the dimension of the constrained space).
    solver_factory : callable, optional
        ``() -> solver`` with ``factor(A)`` and ``solve(B)`` (``secondary.make_spd_solver``).

    Returns
    -------
    values : (k,) float, ascending
    vectors : (N, k) float, ``vectors.T @ diag(m) @ vectors = I``
    """
    K = sp.csr_matrix(K)
    m = np.asarray(m, dtype=float)
    N = len(m)
    r = Q.shape[1]
    if not 1 <= k <= N - r:
        raise ValueError(f"asked for {k} modes, the constrained space has dimension {N - r}")
    s = np.sqrt(m)
    sigma = MODE_SHIFT * float(np.max(K.diagonal() / m))
    if N <= DENSE_LIMIT or k > N // 4:
        values, vectors = _dense(K, m, s, Q, k)
    else:
        values, vectors = _lanczos(K, m, s, Q, k, sigma, solver_factory)
    if r:
        vectors = vectors - Q @ (Q.T @ vectors)
        # re-orthonormalise in the mass metric after the projection (a tiny change)
        G = vectors.T @ (m[:, None] * vectors)
        vectors = vectors @ np.linalg.inv(np.linalg.cholesky(G)).T
    return values, vectors


def _dense(K, m, s, Q, k):
    N = len(m)
    if Q.shape[1]:
        full, _ = np.linalg.qr(Q, mode="complete")  # (N, N): Q's span, then its complement
        Z = full[:, Q.shape[1]:]
    else:
        Z = np.eye(N)
    Kd = K.toarray()
    A = Z.T @ Kd @ Z
    B = Z.T @ (m[:, None] * Z)
    values, C = sla.eigh(0.5 * (A + A.T), 0.5 * (B + B.T), subset_by_index=(0, k - 1))
    return values, Z @ C


def _lanczos(K, m, s, Q, k, sigma, solver_factory):
    solver = (solver_factory or make_spd_solver)()
    solver.factor(sp.csc_matrix(K + sp.diags(sigma * m)))
    N = len(m)
    if Q.shape[1]:
        KQ = np.asarray(solver.solve(Q)).reshape(N, -1)
        S = sla.cho_factor(Q.T @ KQ, lower=True)
    else:
        KQ, S = None, None

    def T(y):
        y = np.asarray(y).reshape(N, -1)
        b = np.asarray(solver.solve(s[:, None] * y)).reshape(N, -1)
        if KQ is not None:
            b = b - KQ @ sla.cho_solve(S, Q.T @ b)
        return s[:, None] * b

    op = spla.LinearOperator((N, N), matvec=T, matmat=T, dtype=float)
    rng = np.random.default_rng(0)
    v0 = T(rng.standard_normal(N)).ravel()  # a start in the constrained space
    mu, V = spla.eigsh(op, k=k, which="LA", v0=v0, ncv=min(N - 1, max(2 * k + 1, k + 32)))
    order = np.argsort(-mu)
    mu, V = mu[order], V[:, order]
    values = 1.0 / mu - sigma
    return values, V / s[:, None]
