"""The surface that collides: collision vertices as an affine map of the solve's ``u_c``.

The collision vertices are ``V(u_c) = base + W u_c`` (each row a point, ``W`` acting on
the (n, 3) sim displacement), where ``base`` is the surface's position with no secondary
motion. Two choices:

- the render surface (:meth:`ContactSurface.from_embedding`): ``W = diag(mask) E``, the
  points as written (primary points plus ``mask * E u_c``), what the viewer sees; seam
  vertices split at one rest position are welded into one collision vertex;
- the sim mesh's boundary (:meth:`ContactSurface.from_tet_boundary`): ``W`` selects the
  boundary vertices and ``base = X + u_r`` there (cheaper, but a voxel lattice's
  boundary stands off the render surface by up to a cell).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..mesh.boundary import boundary_faces

__all__ = ["ContactSurface", "Obstacles"]


@dataclass(frozen=True)
class ContactSurface:
    """A triangle surface moved by the sim mesh.

    Attributes
    ----------
    rest : (k, 3) float
        Collision vertices at rest (metres).
    faces : (f, 3) int32
        Triangles into the collision vertices.
    W : (k, n) sparse csr
        Collision vertex displacement from sim vertex displacement (per axis).
    points : (r,) int or None
        For a render surface: the collision vertex of each render point (welding).
    sim_vertices : (k,) int or None
        For a sim boundary: the sim vertex of each collision vertex (``base`` is then
        ``X + u_r`` at these vertices).
    """

    rest: np.ndarray
    faces: np.ndarray
    W: sp.csr_matrix
    points: np.ndarray | None = None
    sim_vertices: np.ndarray | None = None

    @property
    def n_vertices(self) -> int:
        return len(self.rest)

    @property
    def S(self) -> sp.csr_matrix:
        """(3k, 3n) ``W`` on dof vectors (x, y, z interleaved)."""
        return sp.kron(self.W, sp.identity(3), format="csr")

    def weld(self, P: np.ndarray) -> np.ndarray:
        """(k, 3) the collision vertices of render points ``P`` (r, 3)."""
        out = np.empty((self.n_vertices, 3))
        out[self.points] = P
        return out

    @classmethod
    def from_embedding(cls, rest_points, triangles, E, mask=None) -> "ContactSurface":
        """The render surface: ``rest_points`` (r, 3) m, ``triangles`` (f, 3), the
        embedding ``E`` (r, n) and the blend mask (r,) in [0, 1] (None: 1)."""
        P = np.asarray(rest_points, dtype=float)
        uniq, first, inverse = np.unique(P, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        F = inverse[np.asarray(triangles, dtype=np.int64)]
        keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
        W = sp.csr_matrix(E)
        if mask is not None:
            W = sp.diags(np.asarray(mask, dtype=float)) @ W
        W = sp.csr_matrix(W[first])
        return cls(rest=uniq, faces=np.ascontiguousarray(F[keep], dtype=np.int32), W=W,
                   points=inverse)

    @classmethod
    def from_tet_boundary(cls, mesh) -> "ContactSurface":
        """The boundary of a tet mesh (``mesh.X`` (n, 3), ``mesh.T`` (t, 4))."""
        B = boundary_faces(mesh.T)
        verts, F = np.unique(B, return_inverse=True)
        F = F.reshape(-1, 3)
        n = mesh.n_vertices
        W = sp.csr_matrix((np.ones(len(verts)), (np.arange(len(verts)), verts)),
                          shape=(len(verts), n))
        return cls(rest=np.asarray(mesh.X, float)[verts],
                   faces=np.ascontiguousarray(F, dtype=np.int32), W=W, sim_vertices=verts)


class Obstacles:
    """Kinematic meshes (props, floors) as one triangle soup.

    Parameters
    ----------
    faces : (f, 3) int
        Triangles into the obstacle vertices (all obstacles concatenated).
    """

    def __init__(self, faces, n_vertices: int):
        self.faces = np.ascontiguousarray(faces, dtype=np.int32)
        self.n_vertices = int(n_vertices)
