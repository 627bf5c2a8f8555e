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

from .mesh import (boundary_faces, deformation_gradient_operator,
                   deformation_gradients, edge_matrix_inverses, nonpositive_tets,
                   shape_gradients, signed_volumes, tet_laplacian)

__all__ = ["TetMesh"]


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

    #: its element kind (see :func:`secondary.body.make_body`)
    element_kind = "tet"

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
        bad = nonpositive_tets(vol)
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
        return edge_matrix_inverses(self.X, self.T)

    @cached_property
    def shape_gradients(self) -> np.ndarray:
        """(t, 4, 3) gradients of the barycentric shape functions ``G[e, a, j]``."""
        return shape_gradients(self.X, self.T, edge_inverses=self.Dm_inv)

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
        return deformation_gradients(x, self.T, self.shape_gradients)

    @cached_property
    def gradient_operator(self) -> sp.csr_matrix:
        """(9t, 3n) sparse operator ``B`` with ``B @ x = vec(F)`` for all elements stacked."""
        return deformation_gradient_operator(self.T, self.shape_gradients, self.n_vertices)

    @cached_property
    def laplacian(self) -> sp.csr_matrix:
        """(n, n) positive semi-definite linear-FEM (cotangent) Laplacian.

        ``L = sum_e vol_e G_e G_e^T``: the stiffness matrix of the Dirichlet energy.
        """
        return tet_laplacian(self.X, self.T, volumes=self.volumes, gradients=self.shape_gradients)

    @cached_property
    def surface_faces(self) -> np.ndarray:
        """(f, 3) outward boundary triangles."""
        return boundary_faces(self.T)

    @cached_property
    def surface_vertices(self) -> np.ndarray:
        """Sorted indices of the vertices on the boundary."""
        return np.unique(self.surface_faces)  # boundary_vertices, from the cached faces
