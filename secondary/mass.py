"""Mass matrices of tet meshes.

Masses are in kilograms when positions are in metres and the density in kg/m^3.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .tetmesh import TetMesh

__all__ = ["lumped_mass", "consistent_mass", "vertex_masses"]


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
    m_e = np.broadcast_to(np.asarray(density, dtype=float), (mesh.n_tets,)) * mesh.volumes
    return np.bincount(mesh.T.ravel(), weights=np.repeat(m_e / 4.0, 4),
                       minlength=mesh.n_vertices)


def lumped_mass(mesh: TetMesh, density=1000.0) -> sp.dia_matrix:
    """(3n, 3n) diagonal lumped mass matrix on interleaved xyz dofs."""
    return sp.diags(np.repeat(vertex_masses(mesh, density), 3)).tocsr()


def consistent_mass(mesh: TetMesh, density=1000.0) -> sp.csr_matrix:
    """(3n, 3n) consistent (linear finite element) mass matrix.

    ``M_ab = rho * vol / 20 * (1 + delta_ab)`` per tet, times the 3x3 identity.
    """
    m_e = np.broadcast_to(np.asarray(density, dtype=float), (mesh.n_tets,)) * mesh.volumes
    local = (np.ones((4, 4)) + np.eye(4)) / 20.0
    vals = m_e[:, None, None] * local  # (t, 4, 4)
    rows = np.broadcast_to(mesh.T[:, :, None], vals.shape).ravel()
    cols = np.broadcast_to(mesh.T[:, None, :], vals.shape).ravel()
    n = mesh.n_vertices
    Mv = sp.csr_matrix((vals.ravel(), (rows, cols)), shape=(n, n))
    return sp.kron(Mv, sp.eye(3), format="csr")
