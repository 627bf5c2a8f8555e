"""Triangle surface meshes at rest (cloth, ears, capes), for the mass-spring energy.

Built on the triangle operators of :mod:`secondary.mesh`; the dof layout is that of
:class:`secondary.tetmesh.TetMesh` (``x.reshape(n, 3)``, interleaved xyz).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .mesh import (degenerate_triangles, triangle_areas, triangle_edges, triangle_laplacian,
                   triangle_vertex_masses)

__all__ = ["SurfaceMesh"]


@dataclass(frozen=True, eq=False)
class SurfaceMesh:
    """A triangle mesh at rest, with the topology and areas spring energies need.

    Parameters
    ----------
    X : (n, 3) float
        Rest positions, in metres for physical stiffnesses.
    F : (f, 3) int
        Triangle vertex indices; every triangle must have positive area. Orientation
        does not matter; non-manifold edges (three or more triangles) are allowed and get
        no bending spring.

    Raises
    ------
    ValueError
        On non-finite positions, indices out of range, or zero-area triangles (their
        count and the first few indices are named).
    """

    #: its element kind (see :func:`secondary.body.make_body`)
    element_kind = "triangle"

    X: np.ndarray
    F: np.ndarray

    def __post_init__(self):
        X = np.array(self.X, dtype=np.float64)
        F = np.array(self.F, dtype=np.int64)
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError(f"surface mesh vertices must have shape (n, 3), got {X.shape}")
        if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
            raise ValueError(f"triangles must have shape (f, 3) with f > 0, got {F.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("surface mesh vertices contain NaN or infinite values")
        if F.min() < 0 or F.max() >= len(X):
            raise ValueError(
                f"triangle indices must lie in [0, {len(X) - 1}], found [{F.min()}, {F.max()}]"
            )
        area = triangle_areas(X, F)
        bad = degenerate_triangles(area)
        if len(bad):
            raise ValueError(
                f"{len(bad)} of {len(F)} rest triangles have zero area "
                f"(first: {bad[:5].tolist()}); remove degenerate triangles"
            )
        for a in (X, F, area):
            a.setflags(write=False)
        object.__setattr__(self, "X", X)
        object.__setattr__(self, "F", F)
        object.__setattr__(self, "areas", area)

    @property
    def n_vertices(self) -> int:
        return len(self.X)

    @property
    def n_faces(self) -> int:
        return len(self.F)

    @property
    def n_dofs(self) -> int:
        return 3 * len(self.X)

    @cached_property
    def diameter(self) -> float:
        """Bounding-box diagonal of the rest shape (m)."""
        return float(np.linalg.norm(self.X.max(axis=0) - self.X.min(axis=0)))

    @cached_property
    def _edge_topology(self):
        """The triangles' :class:`~secondary.mesh.TriangleEdges`."""
        return triangle_edges(self.F)

    @cached_property
    def edges(self) -> np.ndarray:
        """(e, 2) int unique undirected edges, ``i < j``, sorted lexicographically."""
        e = self._edge_topology.edges
        e.setflags(write=False)
        return e

    @cached_property
    def edge_areas(self) -> np.ndarray:
        """(e,) float a third of the area of every triangle adjacent to each edge (m^2).

        Sums to the total area.
        """
        return np.bincount(self._edge_topology.edge_of, weights=np.tile(self.areas / 3.0, 3),
                           minlength=len(self.edges))

    def _opposite_pairs(self, idx: np.ndarray):
        """The vertices opposite the first two half-edges of the edges ``idx``."""
        top = self._edge_topology
        a = top.opposite[top.by_edge[top.first[idx]]]
        b = top.opposite[top.by_edge[top.first[idx] + 1]]
        return a, b

    @cached_property
    def interior_edges(self) -> np.ndarray:
        """(b,) int indices into :attr:`edges` of the edges shared by exactly two triangles."""
        idx = np.flatnonzero(self._edge_topology.valence == 2)
        # two copies of one triangle (either orientation) share an edge but have the same
        # opposite vertex: no bending spring there
        a, b = self._opposite_pairs(idx)
        return idx[a != b]

    @cached_property
    def bending_pairs(self) -> np.ndarray:
        """(b, 2) int the two vertices opposite each interior edge (``i < j``).

        Row ``k`` belongs to ``edges[interior_edges[k]]``. Different edges may give the
        same pair (an octahedron's equator); each is kept as its own spring.
        """
        pairs = np.stack(self._opposite_pairs(self.interior_edges), axis=1)
        pairs = np.sort(pairs, axis=1).reshape(-1, 2)
        pairs.setflags(write=False)
        return pairs

    @cached_property
    def bending_areas(self) -> np.ndarray:
        """(b,) float a third of the areas of the two triangles at each interior edge (m^2)."""
        return self.edge_areas[self.interior_edges]

    @cached_property
    def vertex_areas(self) -> np.ndarray:
        """(n,) float a third of the area of each incident triangle (m^2)."""
        return triangle_vertex_masses(self.X, self.F, areas=self.areas)

    @cached_property
    def laplacian(self) -> sp.csr_matrix:
        """(n, n) positive semi-definite cotangent Laplacian (linear-FEM Dirichlet stiffness).

        ``L = sum_f area_f G_f G_f^T`` with ``G_f`` the gradients of the barycentric
        functions; entry ``(a, b)`` of triangle ``f`` is ``e_a . e_b / (4 area_f)`` with
        ``e_a`` the edge opposite vertex ``a``.
        """
        return triangle_laplacian(self.X, self.F, areas=self.areas)

    @property
    def surface_faces(self) -> np.ndarray:
        """(f, 3) the triangles themselves (the whole mesh is surface)."""
        return self.F

    @cached_property
    def surface_vertices(self) -> np.ndarray:
        """(n,) int every vertex index (the whole mesh is surface)."""
        return np.arange(self.n_vertices)
