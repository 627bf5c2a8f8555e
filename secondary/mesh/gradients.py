"""Gradients of the linear shape functions of tets, and the deformation-gradient operator.

The deformation gradient of tet ``e`` is linear in its vertex positions:
``F_e[i, j] = sum_a x_{T[e, a]}[i] * G[e, a, j]``, where ``G`` (t, 4, 3) holds the
gradients of its four barycentric shape functions. ``vec(F)`` is row-major,
``vec(F)[3 i + j] = F[i, j]``, and dof vectors are vertex-major interleaved xyz.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["edge_matrix_inverses", "shape_gradients", "deformation_gradients",
           "deformation_gradient_operator"]


def edge_matrix_inverses(X: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Inverses of the edge matrices ``D = [x1 - x0, x2 - x0, x3 - x0]`` (edges as columns).

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int
        Non-degenerate tets (a singular ``D`` raises ``numpy.linalg.LinAlgError``).

    Returns
    -------
    (t, 3, 3) float
        ``D^-1``; its rows are the gradients of the shape functions of vertices 1 to 3.
    """
    P = X[T]
    D = np.transpose(P[:, 1:, :] - P[:, :1, :], (0, 2, 1))
    return np.linalg.inv(D)


def shape_gradients(X: np.ndarray, T: np.ndarray, *, edge_inverses=None) -> np.ndarray:
    """Gradients of the barycentric shape functions of every tet.

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int
    edge_inverses : (t, 3, 3) float, optional
        :func:`edge_matrix_inverses` of the same mesh, when already computed.

    Returns
    -------
    G : (t, 4, 3) float
        ``G[e, a]`` is the gradient (1 / units of ``X``) of the hat function of vertex
        ``T[e, a]`` on tet ``e``; the four sum to zero.
    """
    Dinv = edge_matrix_inverses(X, T) if edge_inverses is None else edge_inverses
    G = np.empty((len(Dinv), 4, 3))
    G[:, 1:, :] = Dinv
    G[:, 0, :] = -Dinv.sum(axis=1)
    return G


def deformation_gradients(x: np.ndarray, T: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Deformation gradients of deformed positions.

    Parameters
    ----------
    x : (n, 3) or (3n,) float
        Deformed positions.
    T : (t, 4) int
    G : (t, 4, 3) float
        :func:`shape_gradients` of the rest shape.

    Returns
    -------
    (t, 3, 3) float
    """
    x = np.asarray(x).reshape(-1, 3)
    return np.einsum("tai,taj->tij", x[T], G, optimize=True)


def deformation_gradient_operator(T: np.ndarray, G: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """(9t, 3n) sparse operator ``B`` with ``B @ x = vec(F)`` for all tets stacked.

    Parameters
    ----------
    T : (t, 4) int
    G : (t, 4, 3) float
        :func:`shape_gradients`.
    n_vertices : int

    Returns
    -------
    (9t, 3n) scipy.sparse.csr_matrix
        Row ``9 e + 3 i + j``, column ``3 T[e, a] + i``, value ``G[e, a, j]``.
    """
    t = len(T)
    rows = (9 * np.arange(t)[:, None, None, None] + 3 * np.arange(3)[None, None, :, None]
            + np.arange(3)[None, None, None, :])
    rows = np.broadcast_to(rows, (t, 4, 3, 3))
    cols = np.broadcast_to((3 * T[:, :, None, None] + np.arange(3)[None, None, :, None]),
                           (t, 4, 3, 3))
    vals = np.broadcast_to(G[:, :, None, :], (t, 4, 3, 3))
    return sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())),
                         shape=(9 * t, 3 * n_vertices))
