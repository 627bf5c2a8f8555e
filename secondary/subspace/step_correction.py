"""A reduced step that answers like the full step: the Galerkin step's stiffness and rig
loads corrected, to first order, so that the reduced step reproduces the projection of
the full step's response.

One linearised backward-Euler step of the full space solves ``A u = l`` on the
constraint's null space, ``A = M + h^2 K0`` (``K0`` the rest stiffness), ``l`` the step's
loads times ``h^2``. The Galerkin step ``(I + h^2 B^T K0 B) z = B^T l`` is too stiff:
its answer is not the projection ``B^T M u`` of the full one, even for loads in the span
of ``M B``. With ``G = B^T M A_C^-1 M B`` (``A_C^-1`` the inverse on the null space of
the constraint; ``B`` M-orthonormal),

    (I + h^2 K_s) = G^-1,   K_s = (G^-1 - I) / h^2,   L = G^-1 B^T M A_C^-1  (3q, 3n),

the step ``G^-1 z = L l`` gives exactly ``B^T M u`` for every load ``l`` (``L M B = I``
keeps the in-span loads as they are). Cauchy-Schwarz in the ``A`` norm gives
``G^-1 <= I + h^2 B^T K0 B``: the correction softens, ``dK = B^T K0 B - K_s`` is PSD.

The reduced step subtracts ``h^2/2 z'^T dK z'`` and adds ``z'^T (L - B^T) l_rig`` in the
body's frame (``Z' = Z Q``, as :mod:`.cubature_gap`), where ``l_rig`` are the rig's
loads of the step: the inertia of the rig's acceleration ``M (2 x_n - x_n-1 - x_n+1)``
and its elastic force ``- h^2 K0 (Q^T x_n+1 - X)``, both linear in the rig's parameters
(``T_M``, ``T_K`` (3q, 3, 3, p)). Built for one step ``h`` (the shot's time step over its
substeps), once, at about ``3q + 2p`` solves with one factorisation of ``A``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from secondary import ElasticEnergy
from secondary.linsolve import make_spd_solver

__all__ = ["StepCorrection"]


def _kron_apply_left(Y: np.ndarray, V: np.ndarray) -> np.ndarray:
    """(3q, m) ``kron(Y, I_3)^T V`` for ``V`` (3n, m), rows ordered ``3 k + i``."""
    n, q = Y.shape
    m = V.shape[1]
    return np.einsum("vk,vim->kim", Y, V.reshape(n, 3, m)).reshape(3 * q, m)


class StepCorrection:
    """The linear step-consistency correction of a kron basis (see the module docstring).

    Parameters
    ----------
    mesh : TetMesh
    material : Material
    Y : (n, q) float
        ``B = kron(Y, I_3)``, M-orthonormal.
    M : (3n, 3n) sparse
        The mass matrix.
    Qc : (3n, k) float
        Orthonormal rows of the constraint (``Qc^T u = 0``).
    h : float
        The step the correction is built for.
    J : (3n, p), optional
        The rig Jacobian (for the rig's loads from its parameters).

    Attributes
    ----------
    dK : (3q, 3q) float
        ``B^T K0 B - K_s`` (PSD).
    T_M, T_K : (3q, 3, 3, p) float or None
        ``(L - B^T) M`` and ``(L - B^T) K0`` on the rig's positions, contracted with ``J``:
        ``[(k, i), a, r, P]`` such that ``(D W Q^T x)[(k, i)] = sum T[(k,i),a,r,P] Q[r,a] p_P``.
    c0 : (3q,) float
        ``(L - B^T) K0 X``.
    """

    def __init__(self, mesh, material, Y, M, Qc, h: float, J=None):
        self.h = float(h)
        n, q = Y.shape
        X = mesh.X.ravel()
        K0 = sp.csr_matrix(ElasticEnergy(mesh, material).hessian(X, project=True))
        M = sp.csr_matrix(M)
        A = (M + (h * h) * K0).tocsc()
        lin = make_spd_solver()
        lin.factor(A)
        solve = lin.solve
        Qc = np.asarray(Qc, dtype=float)
        if Qc.shape[1]:
            AQ = np.column_stack([solve(Qc[:, j]) for j in range(Qc.shape[1])])
            S = sla.cho_factor(Qc.T @ AQ)
        else:
            AQ, S = None, None

        def solve_c(b):
            x = np.column_stack([solve(b[:, j]) for j in range(b.shape[1])])
            if AQ is not None:
                x = x - AQ @ sla.cho_solve(S, Qc.T @ x)
            return x

        B = sp.kron(sp.csr_matrix(Y), sp.identity(3), format="csr")  # (3n, 3q)
        MB = np.asarray((M @ B).todense())
        W = solve_c(MB)  # A_C^-1 M B (3n, 3q)
        G = MB.T @ W
        G = 0.5 * (G + G.T)
        Ginv = np.linalg.inv(G)
        Ginv = 0.5 * (Ginv + Ginv.T)
        Kg = np.asarray((B.T @ (K0 @ B)).todense())
        Ks = (Ginv - np.eye(3 * q)) / (h * h)
        dK = Kg - Ks
        self.dK = 0.5 * (dK + dK.T)
        L = Ginv @ W.T  # (3q, 3n)
        D = L - np.asarray(B.T.todense())
        self.c0 = D @ (K0 @ X)
        self.T_M = self.T_K = None
        if J is not None:
            Jd = J.toarray() if sp.issparse(J) else np.asarray(J, dtype=float)
            P = Jd.shape[1]
            DM = np.asarray((M.T @ D.T).T).reshape(3 * q, n, 3)  # D M, M symmetric
            DK = np.asarray((K0.T @ D.T).T).reshape(3 * q, n, 3)
            TM = np.empty((3 * q, 3, 3, P))
            TK = np.empty((3 * q, 3, 3, P))
            for r in range(3):
                Jr = Jd[r::3]  # (n, P)
                for a in range(3):
                    TM[:, a, r] = DM[:, :, a] @ Jr
                    TK[:, a, r] = DK[:, :, a] @ Jr
            self.T_M, self.T_K = TM, TK

    @property
    def has_rig_terms(self) -> bool:
        return self.T_M is not None

    @staticmethod
    def rotate(Tp: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """(3q,) ``sum_{a, r} Tp[:, a, r] Q[r, a]`` for ``Tp = T @ p`` (3q, 3, 3)."""
        return np.einsum("kar,ra->k", Tp, Q)
