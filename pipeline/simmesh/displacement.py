"""Displacements of the render vertices carried onto the sim vertices (point caches)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import factorized

from secondary.mesh import tet_laplacian

__all__ = ["DisplacementTransfer"]


class DisplacementTransfer:
    """Carries displacements of the render vertices onto the sim vertices, exactly for
    affine (so rigid) motions.

    Each frame, the best affine fit of the render displacements is carried exactly
    (``[X 1] A``), and what is left over by the smooth least-squares fit
    ``min |E u - rest|^2 + mu u^T K u`` (``E`` the embedding, ``K`` the FEM Laplacian,
    factorised once), which works whether the render surface is finer or coarser than
    the sim mesh and fills the inside.

    Parameters
    ----------
    X : (n, 3) float
        Sim vertices.
    T : (t, 4) int
        Sim tets, non-degenerate (a :class:`secondary.TetMesh`'s).
    embedding : (r, n) sparse
        ``Embedding.matrix`` of the render vertices.
    points : (r, 3) float
        The render vertices at rest.
    """

    #: weight of the smoothness term against the fit, relative to their diagonals
    SMOOTHING = 1e-2

    def __init__(self, X, T, embedding, points):
        E = sp.csr_matrix(embedding)
        P = np.asarray(points, dtype=float)
        X = np.asarray(X, dtype=float)
        self._Pr_pinv = np.linalg.pinv(np.column_stack([P, np.ones(len(P))]))
        self._Px = np.column_stack([X, np.ones(len(X))])
        self._Pr = np.column_stack([P, np.ones(len(P))])
        K = tet_laplacian(X, np.asarray(T))  # the FEM stiffness matrix
        EtE = (E.T @ E).tocsc()
        mu = self.SMOOTHING * EtE.diagonal().mean() / max(K.diagonal().mean(), 1e-300)
        self._E = E
        self._solve = factorized((EtE + mu * K).tocsc())

    def __call__(self, u_render: np.ndarray) -> np.ndarray:
        """(r, 3) render displacements -> (n, 3) sim displacements."""
        u = np.asarray(u_render, dtype=float)
        A = self._Pr_pinv @ u                       # (4, 3) best affine fit
        rest = u - self._Pr @ A
        b = self._E.T @ rest
        smooth = np.column_stack([self._solve(b[:, k]) for k in range(3)])
        return self._Px @ A + smooth
