"""Mass matrices of tet meshes and triangle surfaces.

Masses are in kilograms when positions are in metres and the density in kg/m^3 (tets) or
kg/m^2 (surfaces).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .mesh import tet_consistent_mass, tet_vertex_masses, triangle_vertex_masses
from .surface import SurfaceMesh
from .tetmesh import TetMesh

__all__ = ["lumped_mass", "consistent_mass", "vertex_masses", "surface_vertex_masses",
           "surface_lumped_mass", "surface_element_mass"]


def vertex_masses(mesh: TetMesh, density=1000.0) -> np.ndarray:
    """Lumped mass of each vertex: a quarter of each incident tet's mass.

    Parameters
    ----------
    mesh : TetMesh
    density : float or (t,) float
        Mass density per element, kg/m^3.

    Returns
    -------
    (n,) float
    """
    return tet_vertex_masses(mesh.X, mesh.T, density, volumes=mesh.volumes)


def lumped_mass(mesh: TetMesh, density=1000.0) -> sp.dia_matrix:
    """(3n, 3n) diagonal lumped mass matrix on interleaved xyz dofs."""
    return sp.diags(np.repeat(vertex_masses(mesh, density), 3)).tocsr()


def consistent_mass(mesh: TetMesh, density=1000.0) -> sp.csr_matrix:
    """(3n, 3n) consistent (linear finite element) mass matrix.

    ``M_ab = rho * vol / 20 * (1 + delta_ab)`` per tet, times the 3x3 identity.
    """
    Mv = tet_consistent_mass(mesh.X, mesh.T, density, volumes=mesh.volumes)
    return sp.kron(Mv, sp.eye(3), format="csr")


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
    """Lumped mass of each vertex of a surface: a third of each incident triangle's mass.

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
    rho = _per_face(areal_density, mesh, "areal_density")
    return triangle_vertex_masses(mesh.X, mesh.F, rho, areas=mesh.areas)


def surface_lumped_mass(mesh: SurfaceMesh, areal_density=1.0) -> sp.csr_matrix:
    """(3n, 3n) diagonal lumped mass matrix (kg) of a surface on interleaved xyz dofs."""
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
        springs of a :class:`~secondary.springs.SpringEnergy` without bending.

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
