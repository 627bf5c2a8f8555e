"""Skinning eigenmodes (Benchekroun et al. 2023): scalar fields whose affine handles
span the secondary motion and keep the complementarity constraint exactly.

Each mode ``w_i`` (n,) is the skinning weight of an affine handle: a displacement of the
subspace is ``u = sum_i w_i [X 1] A_i`` (12 dofs per mode), ``u = B z`` with ``B`` the
LBS Jacobian of the mesh with the weights ``W = [w_1 ... w_m]``. For ``C u = 0`` to hold
for every ``A_i``, each row ``c`` of ``C`` (viewed as ``(n, 3)``) gives 12 linear
conditions on each weight, ``sum_v c[v, r] [X_v 1]_j w[v] = 0`` for ``r < 3, j < 4``.
The modes are the lowest generalised eigenvectors of the (stiffness-weighted) cotangent
Laplacian against the lumped mass on the null space of those conditions, solved exactly
there (:func:`constrained_lowest_modes`), not projected afterwards.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from secondary.constraint import orthonormal_rows
from secondary.mesh import tet_laplacian

from .constrained_eigs import constrained_lowest_modes

__all__ = ["weight_conditions", "vertex_conditions", "weighted_laplacian",
           "skinning_eigenmodes", "free_dimension"]


def weight_conditions(C, X: np.ndarray) -> np.ndarray:
    """(12k, n) conditions ``A w = 0`` on a weight field for ``C B_w = 0``.

    Parameters
    ----------
    C : (k, 3n) array or sparse matrix
        The constraint on displacements (``J^T M`` or ``J^T M Phi``).
    X : (n, 3) float
        Rest positions (the ``[X 1]`` of the affine handles).

    Row ``12 c + 4 r + j`` is ``C[c, 3v + r] * [X_v 1]_j`` over the vertices ``v``.
    """
    Cd = C.toarray() if sp.issparse(C) else np.asarray(C, dtype=float)
    n = len(X)
    X1 = np.hstack([np.asarray(X, dtype=float), np.ones((n, 1))])
    A = Cd.reshape(-1, n, 3)[:, :, :, None] * X1[None, :, None, :]  # (k, n, 3, 4)
    return np.ascontiguousarray(np.transpose(A, (0, 2, 3, 1)).reshape(-1, n))


def vertex_conditions(C, n: int) -> np.ndarray:
    """(3k, n) conditions ``A y = 0`` on a column ``y`` of a vertex basis for
    ``C kron(y, I_3) = 0``: row ``3 c + r`` is ``C[c, 3v + r]`` over the vertices ``v``.

    For an LBS rig (``C = kron(R, I_3)``) only ``k / 3`` of them are independent: 4 per
    handle where :func:`weight_conditions` has 10."""
    Cd = C.toarray() if sp.issparse(C) else np.asarray(C, dtype=float)
    return np.ascontiguousarray(Cd.reshape(-1, n, 3).transpose(0, 2, 1).reshape(-1, n))


def weighted_laplacian(mesh, weights=None) -> sp.csr_matrix:
    """(n, n) linear-FEM Laplacian ``sum_e a_e vol_e G_e G_e^T`` (``a_e`` = 1 if None)."""
    if weights is None:
        return mesh.laplacian
    a = np.broadcast_to(np.asarray(weights, dtype=float), (mesh.n_tets,))
    return tet_laplacian(mesh.X, mesh.T, volumes=a * mesh.volumes,
                         gradients=mesh.shape_gradients)


def skinning_eigenmodes(mesh, C, n_modes: int, masses: np.ndarray, stiffness=None,
                        solver_factory=None, conditions: str = "weights"):
    """The ``n_modes`` lowest constrained skinning eigenmodes of a tet mesh.

    Parameters
    ----------
    mesh : TetMesh
    C : (k, 3n) array or sparse matrix
        Constraint on displacements; the modes' displacements satisfy ``C u = 0``.
    n_modes : int
        At most the dimension of the constrained weight space (``n`` minus the rank of
        :func:`weight_conditions`).
    masses : (n,) float
        Lumped vertex masses (the eigenproblem's metric).
    stiffness : (t,) float or None
        Per-tet weights of the Laplacian (a stiffness map); None for uniform.
    conditions : str
        ``"weights"``: every displacement ``w [X 1] A`` keeps the constraint
        (:func:`weight_conditions`, the authors'); ``"vertex"``: only the weaker
        :func:`vertex_conditions` (the caller then projects the vertex basis).

    Returns
    -------
    W : (n, n_modes) float
        The modes, ``W^T diag(masses) W = I``.
    eigenvalues : (n_modes,) float, ascending
    """
    Q = _condition_basis(mesh, C, conditions)
    L = weighted_laplacian(mesh, stiffness)
    free = mesh.n_vertices - Q.shape[1]
    if n_modes > free:
        raise ValueError(f"{n_modes} skinning modes asked for, but the constraint leaves a "
                         f"weight space of dimension {free} on this mesh: ask for at most "
                         f"{free}")
    values, W = constrained_lowest_modes(L, masses, Q, n_modes, solver_factory)
    return W, values


def _condition_basis(mesh, C, conditions: str) -> np.ndarray:
    if conditions == "weights":
        return orthonormal_rows(weight_conditions(C, mesh.X))
    if conditions == "vertex":
        return orthonormal_rows(vertex_conditions(C, mesh.n_vertices))
    raise ValueError(f"conditions must be 'weights' or 'vertex', got {conditions!r}")


def free_dimension(mesh, C, conditions: str = "weights") -> int:
    """Dimension of the weight space the constraint leaves (the most modes possible)."""
    return mesh.n_vertices - _condition_basis(mesh, C, conditions).shape[1]
