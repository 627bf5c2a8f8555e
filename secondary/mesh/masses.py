"""Vertex masses of tet and triangle meshes: lumped (per vertex) and consistent.

With ``density`` 1 these are vertex volumes (tets) and vertex areas (triangles); with
a density in kg/m^3 (tets) or kg/m^2 (triangles) and positions in metres, kilograms.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .triangles import triangle_areas
from .volumes import signed_volumes

__all__ = ["tet_vertex_masses", "tet_consistent_mass", "triangle_vertex_masses"]


def _element_masses(density, measures: np.ndarray) -> np.ndarray:
    return np.broadcast_to(np.asarray(density, dtype=float), (len(measures),)) * measures


def tet_vertex_masses(X: np.ndarray, T: np.ndarray, density=1.0, *, volumes=None) -> np.ndarray:
    """Lumped mass of each vertex: a quarter of each incident tet's mass.

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int
    density : float or (t,) float
        Mass per unit volume of each tet.
    volumes : (t,) float, optional
        Positive tet volumes, when already computed (default ``|signed_volumes(X, T)|``).

    Returns
    -------
    (n,) float
        Sums to ``sum_e density_e * vol_e``; 0 for vertices in no tet.
    """
    vol = np.abs(signed_volumes(X, T)) if volumes is None else volumes
    m_e = _element_masses(density, vol)
    return np.bincount(np.asarray(T).ravel(), weights=np.repeat(m_e / 4.0, 4),
                       minlength=len(X))


def tet_consistent_mass(X: np.ndarray, T: np.ndarray, density=1.0, *,
                        volumes=None) -> sp.csr_matrix:
    """(n, n) consistent (linear finite element) mass matrix of a scalar field.

    ``M_ab = density * vol / 20 * (1 + delta_ab)`` per tet: ``u^T M u`` is the exact
    ``integral density u^2`` of the piecewise linear ``u``.

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int
    density : float or (t,) float
    volumes : (t,) float, optional
        Positive tet volumes, when already computed.

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix
        Symmetric positive definite on the vertices of the tets; entries sum to the mass.
    """
    vol = np.abs(signed_volumes(X, T)) if volumes is None else volumes
    m_e = _element_masses(density, vol)
    local = (np.ones((4, 4)) + np.eye(4)) / 20.0
    vals = m_e[:, None, None] * local  # (t, 4, 4)
    rows = np.broadcast_to(T[:, :, None], vals.shape).ravel()
    cols = np.broadcast_to(T[:, None, :], vals.shape).ravel()
    n = len(X)
    return sp.csr_matrix((vals.ravel(), (rows, cols)), shape=(n, n))


def triangle_vertex_masses(X: np.ndarray, F: np.ndarray, density=1.0, *,
                           areas=None) -> np.ndarray:
    """Lumped mass of each vertex: a third of each incident triangle's mass.

    Parameters
    ----------
    X : (n, 3) float
    F : (f, 3) int
    density : float or (f,) float
        Mass per unit area of each triangle (1: vertex areas).
    areas : (f,) float, optional
        :func:`~secondary.mesh.triangles.triangle_areas`, when already computed.

    Returns
    -------
    (n,) float
        Sums to ``sum_f density_f * area_f``; 0 for vertices in no triangle.
    """
    A = triangle_areas(X, F) if areas is None else areas
    m_f = _element_masses(density, A)
    return np.bincount(np.asarray(F).ravel(), weights=np.repeat(m_f / 3.0, 3),
                       minlength=len(X))
