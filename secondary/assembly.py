"""Assembly of per-element gradients and Hessians into global vectors and sparse matrices.

The sparsity pattern of a mesh never changes, so :class:`SparseAssembler` works it out
once (a CSR pattern and, for every element entry, the position it sums into) and each
``assemble`` call is a single ``np.bincount`` over the element values.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .kernels.selection import active_kernels
from .tolerances import ELEMENT_BLOCK

__all__ = ["SparseAssembler", "tet_element_hessians", "tet_element_forces", "tet_gradient_blocks"]


class SparseAssembler:
    """Sums element matrices ``(t, k, k)`` on dofs ``element_dofs`` into a CSR matrix.

    Parameters
    ----------
    element_dofs : (t, k) int
        Global dof indices of each element's local dofs.
    n_dofs : int
        Size of the global system.
    extra_pattern : sparse matrix, optional
        A matrix whose nonzeros must be part of the pattern as well (for example a
        consistent mass matrix or the diagonal), so that it can be added in place.
    """

    def __init__(self, element_dofs: np.ndarray, n_dofs: int, extra_pattern=None):
        dofs = np.asarray(element_dofs, dtype=np.int64)
        t, k = dofs.shape
        self.element_dofs = dofs
        self.n_dofs = int(n_dofs)
        rows = np.repeat(dofs, k, axis=1).ravel()
        cols = np.tile(dofs, (1, k)).ravel()
        keys = rows * self.n_dofs + cols
        diag = np.arange(self.n_dofs, dtype=np.int64) * (self.n_dofs + 1)
        extra = [diag]
        if extra_pattern is not None:
            E = sp.coo_matrix(extra_pattern)
            extra.append(E.row.astype(np.int64) * self.n_dofs + E.col)
        all_keys = np.concatenate([keys] + extra)
        unique, inverse = np.unique(all_keys, return_inverse=True)
        inverse = inverse.ravel()
        self._map = np.ascontiguousarray(inverse[: len(keys)], dtype=np.int64)
        self._diag = inverse[len(keys): len(keys) + self.n_dofs]
        # summing element entries into the pattern is a sparse mat-vec (faster than
        # np.bincount with weights)
        self._scatter = sp.csr_matrix(
            (np.ones(len(keys)), (self._map, np.arange(len(keys)))), shape=(len(unique), len(keys)))
        self.nnz = len(unique)
        self._keys = unique
        self.indices = (unique % self.n_dofs).astype(np.int32)
        row_of = unique // self.n_dofs
        self.indptr = np.searchsorted(row_of, np.arange(self.n_dofs + 1)).astype(np.int32)

    def positions(self, A) -> tuple[np.ndarray, np.ndarray]:
        """Data positions and values of a constant sparse matrix inside the pattern.

        Use with :meth:`assemble` (``add=``) to add ``A`` without re-forming the pattern.
        """
        A = sp.csr_matrix(A)
        A.sum_duplicates()
        coo = A.tocoo()
        glob = coo.row.astype(np.int64) * self.n_dofs + coo.col
        pos = np.searchsorted(self._keys, glob)
        if np.any(pos >= self.nnz) or np.any(self._keys[np.minimum(pos, self.nnz - 1)] != glob):
            raise ValueError("matrix has entries outside the assembled pattern")
        return pos, coo.data.copy()

    def assemble(self, Ke: np.ndarray | None, diagonal=None, add=()) -> sp.csr_matrix:
        """Sum element matrices into a CSR matrix with the fixed pattern.

        Parameters
        ----------
        Ke : (t, k, k) float or None
            Element matrices (None: only the extra terms).
        diagonal : (n_dofs,) float, optional
            Added to the diagonal (a lumped mass, a regularisation).
        add : iterable of (positions, values)
            Constant matrices from :meth:`positions`, each added in place.
        """
        if Ke is None:
            data = np.zeros(self.nnz)
        elif active_kernels() == "numba" and len(self._map) == np.size(Ke):
            from .kernels.tets import scatter_sum

            data = scatter_sum(self._map, np.ascontiguousarray(Ke, dtype=np.float64).ravel(),
                               self.nnz)
        else:
            data = self._scatter @ np.asarray(Ke, dtype=np.float64).ravel()
        if diagonal is not None:
            data[self._diag] += diagonal
        for pos, vals in add:
            data[pos] += vals
        return sp.csr_matrix((data, self.indices, self.indptr),
                             shape=(self.n_dofs, self.n_dofs))

    def vector(self, fe: np.ndarray) -> np.ndarray:
        """Sum element vectors ``(t, k)`` into a global ``(n_dofs,)`` vector."""
        return np.bincount(self.element_dofs.ravel(), weights=np.asarray(fe).ravel(),
                           minlength=self.n_dofs)


def tet_element_forces(P: np.ndarray, G: np.ndarray, vol: np.ndarray) -> np.ndarray:
    """Element gradients ``dE_e/dx_e`` from first Piola-Kirchhoff stresses.

    Parameters
    ----------
    P : (t, 3, 3) float
        dpsi/dF per element.
    G : (t, 4, 3) float
        Shape-function gradients.
    vol : (t,) float
        Rest volumes.

    Returns
    -------
    (t, 12) float
        Ordered ``3 * a + i`` (vertex a, coordinate i).
    """
    f = np.matmul(G, np.transpose(P, (0, 2, 1)))  # (t, 4, 3): sum_j P[i, j] G[a, j]
    return (f * vol[:, None, None]).reshape(len(P), 12)


def tet_gradient_blocks(G: np.ndarray, vol: np.ndarray | None = None) -> np.ndarray:
    """(t, 9, 12) per-element maps ``D_e`` from element dofs to row-major ``vec(F_e)``.

    ``D[e, 3i + j, 3a + k] = G[e, a, j] * delta_ik``; scaled by ``sqrt(vol)`` when given,
    so that ``D^T H D`` is directly the element Hessian.
    """
    t = len(G)
    D = np.einsum("taj,ik->tijak", G, np.eye(3)).reshape(t, 9, 12)
    if vol is not None:
        D *= np.sqrt(vol)[:, None, None]
    return np.ascontiguousarray(D)




def tet_element_hessians(H: np.ndarray, G: np.ndarray, vol: np.ndarray,
                         D: np.ndarray | None = None) -> np.ndarray:
    """Element Hessians ``d2E_e/dx_e^2`` from ``d2psi/dvec(F)^2``.

    Parameters
    ----------
    H : (t, 9, 9) float
        Hessian of the energy density in row-major vec(F).
    G : (t, 4, 3) float
        Shape-function gradients.
    vol : (t,) float
        Rest volumes.
    D : (t, 9, 12) float, optional
        ``tet_gradient_blocks(G, vol)``, precomputed.

    Returns
    -------
    (t, 12, 12) float
        ``K[(a, i), (b, k)] = vol * sum_jl G[a, j] H[(i, j), (k, l)] G[b, l]``.
    """
    if D is None:
        D = tet_gradient_blocks(G, vol)
    t = len(H)
    K = np.empty((t, 12, 12))
    for s in range(0, t, ELEMENT_BLOCK):
        e = slice(s, s + ELEMENT_BLOCK)
        De = D[e]
        np.matmul(np.transpose(De, (0, 2, 1)), np.matmul(H[e], De), out=K[e])
    return K
