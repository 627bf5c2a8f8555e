"""Cotangent (linear finite element) Laplacians of tet and triangle meshes, and the graph
Laplacian of their edges.

All are positive semi-definite stiffness matrices ``K`` (libigl's ``cotmatrix`` is
``-K``): ``u^T K u`` is the Dirichlet energy ``integral |grad u|^2`` of the piecewise
linear ``u``, so constants are in the null space and rows sum to zero.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .gradients import shape_gradients
from .triangles import triangle_areas
from .volumes import signed_volumes

__all__ = ["tet_laplacian", "triangle_laplacian", "edge_graph_laplacian"]


def tet_laplacian(X: np.ndarray, T: np.ndarray, *, volumes=None, gradients=None) -> sp.csr_matrix:
    """The cotangent stiffness matrix of a tet mesh.

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int
        Non-degenerate tets, either orientation.
    volumes : (t,) float, optional
        Positive tet volumes, when already computed (default ``|signed_volumes(X, T)|``).
    gradients : (t, 4, 3) float, optional
        :func:`~secondary.mesh.gradients.shape_gradients`, when already computed.

    Returns
    -------
    K : (n, n) scipy.sparse.csr_matrix
        ``K[a, b] = sum_e vol_e grad(phi_a) . grad(phi_b)`` (units of ``X``): symmetric,
        positive semi-definite, exact (zero rows) on linear functions at interior vertices.
    """
    vol = np.abs(signed_volumes(X, T)) if volumes is None else volumes
    G = shape_gradients(X, T) if gradients is None else gradients
    K = vol[:, None, None] * np.matmul(G, np.transpose(G, (0, 2, 1)))
    rows = np.broadcast_to(T[:, :, None], K.shape).ravel()
    cols = np.broadcast_to(T[:, None, :], K.shape).ravel()
    n = len(X)
    return sp.csr_matrix((K.ravel(), (rows, cols)), shape=(n, n))


def triangle_laplacian(X: np.ndarray, F: np.ndarray, *, areas=None) -> sp.csr_matrix:
    """The cotangent stiffness matrix of a triangle mesh (in 3D).

    Parameters
    ----------
    X : (n, 3) float
    F : (f, 3) int
        Triangles of positive area, either orientation.
    areas : (f,) float, optional
        :func:`~secondary.mesh.triangles.triangle_areas`, when already computed.

    Returns
    -------
    K : (n, n) scipy.sparse.csr_matrix
        ``sum_f area_f G_f G_f^T`` with ``G_f`` the gradients of the barycentric
        functions: entry ``(a, b)`` of triangle ``f`` is ``e_a . e_b / (4 area_f)`` with
        ``e_a`` the edge opposite vertex ``a`` (dimensionless).
    """
    A = triangle_areas(X, F) if areas is None else areas
    P = X[F]
    e = np.stack([P[:, 2] - P[:, 1], P[:, 0] - P[:, 2], P[:, 1] - P[:, 0]], axis=1)
    K = np.matmul(e, np.transpose(e, (0, 2, 1))) / (4.0 * A)[:, None, None]
    rows = np.broadcast_to(F[:, :, None], K.shape).ravel()
    cols = np.broadcast_to(F[:, None, :], K.shape).ravel()
    n = len(X)
    return sp.csr_matrix((K.ravel(), (rows, cols)), shape=(n, n))


#: the six edges of a tet as pairs of its corners
_TET_EDGES = [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]


def edge_graph_laplacian(T: np.ndarray, n_vertices: int):
    """Graph Laplacian of the edges of tets, each edge weighted by the tets around it.

    Parameters
    ----------
    T : (t, 4) int
    n_vertices : int

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix
        ``D - A``: symmetric, positive semi-definite, rows summing to zero.
    A : (n, n) scipy.sparse.csr_matrix
        The symmetric adjacency: ``A[i, j]`` is the number of tets with edge ``(i, j)``.
    """
    n = n_vertices
    e = T[:, _TET_EDGES].reshape(-1, 2)
    A = sp.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    A = (A + A.T).tocsr()
    L = sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A
    return L, A
