"""Tetrahedral meshes: rest shapes, volumes and the deformation-gradient operator.

Conventions used throughout ``secondary``:

- Positions of ``n`` vertices are ``(n, 3)`` arrays; a dof vector is the same data
  flattened vertex-major, ``x.reshape(n, 3)`` (length ``3n``, interleaved xyz).
- ``vec(F)`` is row-major: ``vec(F)[3*i + j] = F[i, j]``, i.e. ``F.reshape(t, 9)``.
- A tet ``(a, b, c, d)`` is positively oriented when
  ``det([xb - xa, xc - xa, xd - xa]) > 0``.

The deformation gradient of element ``e`` is linear in its vertex positions:
``F_e[i, j] = sum_a x_{T[e, a]}[i] * G[e, a, j]``, where ``G`` (t, 4, 3) holds the
gradients of the four barycentric shape functions.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

__all__ = ["TetMesh", "signed_volumes", "boundary_faces"]


def signed_volumes(X: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Signed volumes of tets.

    Parameters
    ----------
    X : (n, 3) float
        Vertex positions.
    T : (t, 4) int
        Tet vertex indices.

    Returns
    -------
    (t,) float
        ``det([x1 - x0, x2 - x0, x3 - x0]) / 6``: positive for positively oriented tets.
    """
    P = X[T]
    D = P[:, 1:, :] - P[:, :1, :]
    return np.linalg.det(D) / 6.0


def boundary_faces(T: np.ndarray) -> np.ndarray:
    """Faces that belong to exactly one tet, oriented outwards.

    Parameters
    ----------
    T : (t, 4) int
        Positively oriented tets.

    Returns
    -------
    (f, 3) int
        Boundary triangles with outward normals (counter-clockwise seen from outside).
    """
    # the faces opposite vertex 0..3, each oriented outwards for a positive tet
    faces = np.concatenate(
        [T[:, [1, 2, 3]], T[:, [0, 3, 2]], T[:, [0, 1, 3]], T[:, [0, 2, 1]]], axis=0
    )
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]


@dataclass(frozen=True, eq=False)
class TetMesh:
    """A tet mesh at rest, with the precomputed quantities every energy needs.

    Parameters
    ----------
    X : (n, 3) float
        Rest positions, in metres for physical materials.
    T : (t, 4) int
        Tet vertex indices; every tet must have positive volume.

    Raises
    ------
    ValueError
        On non-finite positions, indices out of range, or tets with zero or negative
        rest volume (their count and the first few indices are named).
    """

    X: np.ndarray
    T: np.ndarray

    def __post_init__(self):
        X = np.array(self.X, dtype=np.float64, order="C")  # copies: the mesh freezes its own
        T = np.array(self.T, dtype=np.int64, order="C")
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError(f"tet mesh vertices must have shape (n, 3), got {X.shape}")
        if T.ndim != 2 or T.shape[1] != 4 or len(T) == 0:
            raise ValueError(f"tets must have shape (t, 4) with t > 0, got {T.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("tet mesh vertices contain NaN or infinite values")
        if T.min() < 0 or T.max() >= len(X):
            raise ValueError(
                f"tet indices must lie in [0, {len(X) - 1}], found [{T.min()}, {T.max()}]"
            )
        vol = signed_volumes(X, T)
        scale = np.mean(np.abs(vol))
        bad = np.flatnonzero(vol <= 1e-12 * max(scale, np.finfo(float).tiny))
        if len(bad):
            kind = "inverted" if np.all(vol[bad] < 0) else "zero-volume or inverted"
            raise ValueError(
                f"{len(bad)} of {len(T)} rest tets are {kind} (first: {bad[:5].tolist()})"
            )
        X.setflags(write=False)
        T.setflags(write=False)
        object.__setattr__(self, "X", X)
        object.__setattr__(self, "T", T)
        object.__setattr__(self, "volumes", vol)
        vol.setflags(write=False)

    @property
    def n_vertices(self) -> int:
        return len(self.X)

    @property
    def n_tets(self) -> int:
        return len(self.T)

    @property
    def n_dofs(self) -> int:
        return 3 * len(self.X)

    @cached_property
    def Dm_inv(self) -> np.ndarray:
        """(t, 3, 3) inverses of the rest edge matrices ``[X1 - X0, X2 - X0, X3 - X0]``."""
        P = self.X[self.T]
        Dm = np.transpose(P[:, 1:, :] - P[:, :1, :], (0, 2, 1))
        return np.linalg.inv(Dm)

    @cached_property
    def shape_gradients(self) -> np.ndarray:
        """(t, 4, 3) gradients of the barycentric shape functions ``G[e, a, j]``."""
        Dinv = self.Dm_inv
        G = np.empty((self.n_tets, 4, 3))
        G[:, 1:, :] = Dinv
        G[:, 0, :] = -Dinv.sum(axis=1)
        return G

    @cached_property
    def element_dofs(self) -> np.ndarray:
        """(t, 12) global dof indices of each element, ordered ``3 * a + i``."""
        return (3 * self.T[:, :, None] + np.arange(3)).reshape(self.n_tets, 12)

    @cached_property
    def diameter(self) -> float:
        """Bounding-box diagonal of the rest shape (the scale of scale-free tolerances)."""
        return float(np.linalg.norm(self.X.max(axis=0) - self.X.min(axis=0)))

    def deformation_gradients(self, x: np.ndarray) -> np.ndarray:
        """Deformation gradients of deformed positions.

        Parameters
        ----------
        x : (n, 3) or (3n,) float
            Deformed positions.

        Returns
        -------
        (t, 3, 3) float
        """
        x = np.asarray(x).reshape(-1, 3)
        return np.einsum("tai,taj->tij", x[self.T], self.shape_gradients, optimize=True)

    @cached_property
    def gradient_operator(self) -> sp.csr_matrix:
        """(9t, 3n) sparse operator ``B`` with ``B @ x = vec(F)`` for all elements stacked."""
        t = self.n_tets
        G = self.shape_gradients
        # row 9e + 3i + j, column 3 T[e, a] + i, value G[e, a, j]
        rows = (9 * np.arange(t)[:, None, None, None] + 3 * np.arange(3)[None, None, :, None]
                + np.arange(3)[None, None, None, :])
        rows = np.broadcast_to(rows, (t, 4, 3, 3))
        cols = np.broadcast_to((3 * self.T[:, :, None, None] + np.arange(3)[None, None, :, None]),
                               (t, 4, 3, 3))
        vals = np.broadcast_to(G[:, :, None, :], (t, 4, 3, 3))
        return sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())),
                             shape=(9 * t, self.n_dofs))

    @cached_property
    def laplacian(self) -> sp.csr_matrix:
        """(n, n) positive semi-definite linear-FEM (cotangent) Laplacian.

        ``L = sum_e vol_e G_e G_e^T``: the stiffness matrix of the Dirichlet energy.
        """
        K = self.volumes[:, None, None] * np.matmul(self.shape_gradients,
                                                     np.transpose(self.shape_gradients, (0, 2, 1)))
        rows = np.broadcast_to(self.T[:, :, None], K.shape).ravel()
        cols = np.broadcast_to(self.T[:, None, :], K.shape).ravel()
        n = self.n_vertices
        return sp.csr_matrix((K.ravel(), (rows, cols)), shape=(n, n))

    @cached_property
    def surface_faces(self) -> np.ndarray:
        """(f, 3) outward boundary triangles."""
        return boundary_faces(self.T)

    @cached_property
    def surface_vertices(self) -> np.ndarray:
        """Sorted indices of the vertices on the boundary."""
        return np.unique(self.surface_faces)
