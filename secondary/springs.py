"""Mass-spring energy of a triangle surface mesh (cloth, ears, capes).

Springs are the unique edges of the triangles (stretch) and, optionally, one spring per
interior edge between the two vertices opposite it (bending). A spring ``s`` between
vertices ``(i, j)`` with rest length ``L_s`` stores

    E_s = 1/2 k_s (l_s - L_s)^2,    l_s = |x_i - x_j|,    k_s = stiffness * A_s / L_s^2

where ``A_s`` is a third of the rest area of each triangle adjacent to the spring's edge.
With ``stiffness`` a membrane modulus (N/m), ``sum_s A_s`` is the total area, so a
uniform strain ``eps`` stores ``~1/2 stiffness eps^2 * area`` at any resolution.

:class:`SpringEnergy` has the interface of :class:`secondary.elastic.ElasticEnergy`
(value, gradient, projected Hessian over all springs at once, on the same dof layout:
``x.reshape(n, 3)``, interleaved xyz), so :class:`IncrementalPotential` takes it as is.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .assembly import SparseAssembler

__all__ = ["SurfaceMesh", "SpringEnergy", "MassSpring", "triangle_areas", "surface_vertex_masses",
           "surface_lumped_mass", "surface_element_mass", "COLLAPSED_LENGTH"]

#: a spring shorter than this fraction of its rest length is collapsed: its direction is
#: taken from the rest shape and its Hessian is the projected (compression-free) one
COLLAPSED_LENGTH = 1e-10


def triangle_areas(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Areas of triangles.

    Parameters
    ----------
    X : (n, 3) float
        Vertex positions (m).
    F : (f, 3) int
        Triangle vertex indices.

    Returns
    -------
    (f,) float
        ``|(x1 - x0) x (x2 - x0)| / 2`` (m^2).
    """
    P = X[F]
    return 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)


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
        scale = np.mean(area)
        bad = np.flatnonzero(area <= 1e-12 * max(scale, np.finfo(float).tiny))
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
        """Unique edges, each half-edge's edge, edge valences, the half-edges grouped by
        edge (``order[start[e]:start[e] + counts[e]]``) and each half-edge's opposite vertex."""
        F = self.F
        # half-edge k of triangle t joins F[t, k+1], F[t, k+2]; it is opposite F[t, k]
        half = np.concatenate([F[:, [1, 2]], F[:, [2, 0]], F[:, [0, 1]]], axis=0)
        opposite = np.concatenate([F[:, 0], F[:, 1], F[:, 2]])
        edges, inverse, counts = np.unique(np.sort(half, axis=1), axis=0,
                                           return_inverse=True, return_counts=True)
        inverse = inverse.ravel()
        order = np.argsort(inverse, kind="stable")
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        return edges, inverse, counts, order, start, opposite

    @cached_property
    def edges(self) -> np.ndarray:
        """(e, 2) int unique undirected edges, ``i < j``, sorted lexicographically."""
        e = self._edge_topology[0]
        e.setflags(write=False)
        return e

    @cached_property
    def edge_areas(self) -> np.ndarray:
        """(e,) float a third of the area of every triangle adjacent to each edge (m^2).

        Sums to the total area.
        """
        _, inverse, *_ = self._edge_topology
        return np.bincount(inverse, weights=np.tile(self.areas / 3.0, 3),
                           minlength=len(self.edges))

    @cached_property
    def interior_edges(self) -> np.ndarray:
        """(b,) int indices into :attr:`edges` of the edges shared by exactly two triangles."""
        _, _, counts, order, start, opposite = self._edge_topology
        idx = np.flatnonzero(counts == 2)
        # two copies of one triangle (either orientation) share an edge but have the same
        # opposite vertex: no bending spring there
        a = opposite[order[start[idx]]]
        b = opposite[order[start[idx] + 1]]
        return idx[a != b]

    @cached_property
    def bending_pairs(self) -> np.ndarray:
        """(b, 2) int the two vertices opposite each interior edge (``i < j``).

        Row ``k`` belongs to ``edges[interior_edges[k]]``. Different edges may give the
        same pair (an octahedron's equator); each is kept as its own spring.
        """
        _, _, _, order, start, opposite = self._edge_topology
        idx = self.interior_edges
        pairs = np.stack([opposite[order[start[idx]]], opposite[order[start[idx] + 1]]], axis=1)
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
        return np.bincount(self.F.ravel(), weights=np.repeat(self.areas / 3.0, 3),
                           minlength=self.n_vertices)

    @cached_property
    def laplacian(self) -> sp.csr_matrix:
        """(n, n) positive semi-definite cotangent Laplacian (linear-FEM Dirichlet stiffness).

        ``L = sum_f area_f G_f G_f^T`` with ``G_f`` the gradients of the barycentric
        functions; entry ``(a, b)`` of triangle ``f`` is ``e_a . e_b / (4 area_f)`` with
        ``e_a`` the edge opposite vertex ``a``.
        """
        P = self.X[self.F]
        e = np.stack([P[:, 2] - P[:, 1], P[:, 0] - P[:, 2], P[:, 1] - P[:, 0]], axis=1)
        K = np.matmul(e, np.transpose(e, (0, 2, 1))) / (4.0 * self.areas)[:, None, None]
        rows = np.broadcast_to(self.F[:, :, None], K.shape).ravel()
        cols = np.broadcast_to(self.F[:, None, :], K.shape).ravel()
        n = self.n_vertices
        return sp.csr_matrix((K.ravel(), (rows, cols)), shape=(n, n))

    @property
    def surface_faces(self) -> np.ndarray:
        """(f, 3) the triangles themselves (the whole mesh is surface)."""
        return self.F

    @cached_property
    def surface_vertices(self) -> np.ndarray:
        """(n,) int every vertex index (the whole mesh is surface)."""
        return np.arange(self.n_vertices)


def _per_face(value, mesh: SurfaceMesh, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    try:
        v = np.broadcast_to(v, (mesh.n_faces,))
    except ValueError:
        raise ValueError(f"{name} must be a float or one value per triangle "
                         f"({mesh.n_faces}), got shape {v.shape}") from None
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"{name} must be positive and finite")
    return v


def surface_vertex_masses(mesh: SurfaceMesh, areal_density=1.0) -> np.ndarray:
    """Lumped mass of each vertex: a third of each incident triangle's mass.

    Parameters
    ----------
    mesh : SurfaceMesh
    areal_density : float or (f,) float
        Mass per unit rest area, kg/m^2.

    Returns
    -------
    (n,) float
        kg; sums to ``sum_f areal_density_f * area_f``.
    """
    m_f = _per_face(areal_density, mesh, "areal_density") * mesh.areas
    return np.bincount(mesh.F.ravel(), weights=np.repeat(m_f / 3.0, 3),
                       minlength=mesh.n_vertices)


def surface_lumped_mass(mesh: SurfaceMesh, areal_density=1.0) -> sp.csr_matrix:
    """(3n, 3n) diagonal lumped mass matrix (kg) on interleaved xyz dofs."""
    return sp.diags(np.repeat(surface_vertex_masses(mesh, areal_density), 3)).tocsr()


def surface_element_mass(mesh: SurfaceMesh, areal_density=1.0,
                         springs: np.ndarray | None = None) -> np.ndarray:
    """Each spring's share of the lumped mass per dof, for the mass-floored projection.

    Vertex ``v`` splits its mass ``m_v`` evenly over the ``c_v`` springs incident to it;
    spring ``(i, j)`` gets ``min(m_i / c_i, m_j / c_j)``. Summed over the springs at a
    vertex the shares are at most its mass, so ``K_s + share_s I`` positive (semi-)
    definite for every spring keeps the assembled ``K + M`` positive definite.

    Parameters
    ----------
    mesh : SurfaceMesh
    areal_density : float or (f,) float
        kg/m^2.
    springs : (s, 2) int, optional
        The energy's springs (``SpringEnergy.springs``); default ``mesh.edges``, the
        springs of a :class:`SpringEnergy` without bending.

    Returns
    -------
    (s,) float
        kg.
    """
    springs = mesh.edges if springs is None else np.asarray(springs, dtype=np.int64)
    m = surface_vertex_masses(mesh, areal_density)
    count = np.bincount(springs.ravel(), minlength=mesh.n_vertices)
    share = np.divide(m, count, out=np.zeros_like(m), where=count > 0)
    return np.minimum(share[springs[:, 0]], share[springs[:, 1]])


def _per_spring(value, count: int, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    try:
        v = np.broadcast_to(v, (count,))
    except ValueError:
        raise ValueError(f"{name} must be a float or one value per spring ({count}), "
                         f"got shape {v.shape}") from None
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValueError(f"{name} must be nonnegative and finite")
    return v


class SpringEnergy:
    """Mass-spring energy of a surface mesh, vectorised over springs.

    Parameters
    ----------
    mesh : SurfaceMesh
        Rest shape (metres).
    stretch_stiffness : float or (e,) float
        Membrane modulus of the edge springs (N/m), one per ``mesh.edges`` row.
    bending_stiffness : float or (b,) float
        Modulus of the bending springs (N/m), one per ``mesh.bending_pairs`` row; the
        bending springs are only built when some value is positive.

    Attributes
    ----------
    springs : (s, 2) int
        Vertex pairs: the ``e`` edges first, then the bending pairs.
    rest_lengths : (s,) float
        ``L_s`` (m).
    spring_areas : (s,) float
        ``A_s`` (m^2).
    stiffness : (s,) float
        ``k_s = modulus * A_s / L_s^2`` (N/m).
    assembler : SparseAssembler
        Over spring dofs ``(s, 6)`` ordered ``[3i, 3i+1, 3i+2, 3j, 3j+1, 3j+2]``.

    Notes
    -----
    Positions ``x`` are dof vectors ``(3n,)`` (or ``(n, 3)``) of deformed positions.
    Energies are in joules. Springs cannot invert: :meth:`inverted` is always empty and
    :meth:`max_feasible_step` always 1.

    Raises
    ------
    ValueError
        On stiffnesses of the wrong shape, negative or non-finite, or a bending spring
        of zero rest length (two triangles folded flat onto each other).
    """

    def __init__(self, mesh: SurfaceMesh, stretch_stiffness, bending_stiffness=0.0):
        self.mesh = mesh
        e = len(mesh.edges)
        k_stretch = _per_spring(stretch_stiffness, e, "stretch_stiffness")
        springs, areas, moduli = [mesh.edges], [mesh.edge_areas], [k_stretch]
        b = np.asarray(bending_stiffness, dtype=float)
        self.bending = bool(np.any(b > 0))
        if self.bending:
            springs.append(mesh.bending_pairs)
            areas.append(mesh.bending_areas)
            moduli.append(_per_spring(b, len(mesh.bending_pairs), "bending_stiffness"))
        self.n_stretch = e
        self.springs = np.concatenate(springs, axis=0)
        self.spring_areas = np.concatenate(areas)
        d = mesh.X[self.springs[:, 0]] - mesh.X[self.springs[:, 1]]
        self.rest_lengths = np.linalg.norm(d, axis=1)
        short = np.flatnonzero(self.rest_lengths <= 1e-12 * mesh.diameter)
        if len(short):
            raise ValueError(f"{len(short)} of {len(self.springs)} springs have zero rest "
                             f"length (first: {short[:5].tolist()}, the first {e} are "
                             "edges, the rest bending pairs): triangles folded onto each "
                             "other at rest; unfold them or disable bending")
        self.rest_directions = d / self.rest_lengths[:, None]
        self.stiffness = np.concatenate(moduli) * self.spring_areas / self.rest_lengths ** 2
        s = len(self.springs)
        self.element_dofs = (3 * self.springs[:, :, None] + np.arange(3)).reshape(s, 6)
        self.assembler = SparseAssembler(self.element_dofs, mesh.n_dofs)

        self._rest = (self.rest_lengths, self.rest_directions)

    def set_reference(self, x_ref) -> int:
        """Rest lengths from the shape ``x_ref`` (3n,) instead of the rest shape (None).

        The spring constants stay those of the rest shape. Springs that ``x_ref``
        collapses keep their rest length. Returns how many did.
        """
        L0, n0 = self._rest
        if x_ref is None:
            self.rest_lengths, self.rest_directions = L0, n0
            return 0
        x = np.asarray(x_ref, dtype=float).reshape(-1, 3)
        d = x[self.springs[:, 0]] - x[self.springs[:, 1]]
        L = np.linalg.norm(d, axis=1)
        ok = L > 1e-3 * L0
        self.rest_lengths = np.where(ok, L, L0)
        self.rest_directions = np.where(ok[:, None], d / np.where(ok, L, 1.0)[:, None], n0)
        return int(np.sum(~ok))

    @property
    def n_dofs(self) -> int:
        return self.mesh.n_dofs

    @property
    def n_springs(self) -> int:
        return len(self.springs)

    def _geometry(self, x: np.ndarray):
        """Lengths (s,), unit directions (s, 3) and the collapsed mask (s,) at ``x``."""
        x = np.asarray(x, dtype=float)
        if x.size != self.n_dofs:
            raise ValueError(f"positions have {x.size} values, the mesh has {self.n_dofs} "
                             "dofs (3 per vertex)")
        x = x.reshape(-1, 3)
        d = x[self.springs[:, 0]] - x[self.springs[:, 1]]
        l = np.linalg.norm(d, axis=1)
        collapsed = l <= COLLAPSED_LENGTH * self.rest_lengths
        n = np.where(collapsed[:, None], self.rest_directions,
                     d / np.where(collapsed, 1.0, l)[:, None])
        return l, n, collapsed

    def lengths(self, x: np.ndarray) -> np.ndarray:
        """(s,) deformed spring lengths ``l_s`` (m)."""
        return self._geometry(x)[0]

    def element_energies(self, x: np.ndarray) -> np.ndarray:
        """(s,) energies ``1/2 k_s (l_s - L_s)^2`` in joules."""
        l = self.lengths(x)
        return 0.5 * self.stiffness * (l - self.rest_lengths) ** 2

    def energy(self, x: np.ndarray) -> float:
        """Total spring energy (J)."""
        return float(np.sum(self.element_energies(x)))

    def element_gradients(self, x: np.ndarray) -> np.ndarray:
        """(s, 6) ``dE_s/dx_s``: ``[f, -f]`` with ``f = k (l - L) n`` (N)."""
        l, n, _ = self._geometry(x)
        f = (self.stiffness * (l - self.rest_lengths))[:, None] * n
        return np.concatenate([f, -f], axis=1)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """(3n,) gradient dE/dx (N)."""
        return self.assembler.vector(self.element_gradients(x))

    def element_hessians(self, x: np.ndarray, project: bool = True) -> np.ndarray:
        """(s, 6, 6) spring Hessians ``[[K, -K], [-K, K]]`` (N/m).

        ``K = k [n n^T + (1 - L/l) (I - n n^T)]``; with ``project`` the factor
        ``1 - L/l`` is clamped at 0 (compressed springs), which makes every spring
        Hessian positive semi-definite. Collapsed springs (``l`` below
        ``COLLAPSED_LENGTH * L``) always get the projected form along their rest direction.
        """
        l, n, collapsed = self._geometry(x)
        t = 1.0 - self.rest_lengths / np.where(collapsed, 1.0, l)
        t[collapsed] = 0.0
        if project:
            np.maximum(t, 0.0, out=t)
        k = self.stiffness
        nn = n[:, :, None] * n[:, None, :]
        K = (k * (1.0 - t))[:, None, None] * nn + (k * t)[:, None, None] * np.eye(3)
        H = np.empty((len(K), 6, 6))
        H[:, :3, :3] = K
        H[:, 3:, 3:] = K
        H[:, :3, 3:] = -K
        H[:, 3:, :3] = -K
        return H

    def hessian(self, x: np.ndarray, project: bool = True, diagonal=None) -> sp.csr_matrix:
        """(3n, 3n) Hessian (N/m); ``diagonal`` (3n,) is added in place (a lumped mass)."""
        return self.assembler.assemble(self.element_hessians(x, project), diagonal=diagonal)

    def inverted(self, x: np.ndarray) -> np.ndarray:
        """Always empty: springs cannot invert."""
        return np.empty(0, dtype=np.int64)

    def max_feasible_step(self, x: np.ndarray, dx: np.ndarray, eta: float = 0.1) -> float:
        """Always 1: no step inverts a spring."""
        return 1.0


@dataclass(frozen=True)
class MassSpring:
    """The material of a :class:`SurfaceMesh` body in :class:`secondary.Solver`.

    Attributes
    ----------
    stretch_stiffness : float
        Membrane modulus of the edge springs, N/m.
    bending_stiffness : float
        Modulus of the springs across interior edges, N/m (0: no bending springs).
    """

    stretch_stiffness: float
    bending_stiffness: float = 0.0

    def __post_init__(self):
        if not self.stretch_stiffness > 0 or not self.bending_stiffness >= 0:
            raise ValueError("mass-spring stiffnesses must be positive (bending may be 0), "
                             f"got {self.stretch_stiffness}, {self.bending_stiffness}")

    def energy(self, mesh: "SurfaceMesh") -> "SpringEnergy":
        return SpringEnergy(mesh, self.stretch_stiffness, self.bending_stiffness)
