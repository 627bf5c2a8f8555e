"""Mass matrices of tet meshes and of triangle surfaces (and the springs' shares)."""

import numpy as np
import pytest
import scipy.sparse as sp

from secondary.mass import (consistent_mass, lumped_mass, surface_element_mass,
                            surface_lumped_mass, surface_vertex_masses, vertex_masses)
from secondary.springs import SpringEnergy
from secondary.surface import SurfaceMesh
from secondary.tetmesh import TetMesh
from tests.conftest import box_tets
from tests.secondary.surface_meshes import grid


def _energy(rng, mesh, bending=True):
    """Springs with random per-spring stretch moduli and a scalar bending modulus."""
    k = 200.0 * (1.0 + rng.random(len(mesh.edges)))
    return SpringEnergy(mesh, k, bending_stiffness=50.0 if bending else 0.0)


def test_masses():
    X, T = box_tets(2, 1, 1, size=(2.0, 1.0, 1.0))
    mesh = TetMesh(X, T)
    assert vertex_masses(mesh, 500.0).sum() == pytest.approx(1000.0)
    Ml = lumped_mass(mesh, 500.0)
    Mc = consistent_mass(mesh, 500.0)
    ones = np.tile([1.0, 0.0, 0.0], mesh.n_vertices)
    # both integrate a constant field to the total mass
    assert ones @ Ml @ ones == pytest.approx(1000.0)
    assert ones @ Mc @ ones == pytest.approx(1000.0)
    assert np.linalg.eigvalsh(Mc.toarray()).min() > 0
    # kinetic energy of a linear field is exact only for the consistent mass
    v = np.column_stack([X[:, 0], np.zeros(len(X)), np.zeros(len(X))]).ravel()
    exact = 500.0 * (8.0 / 3.0)  # rho * integral of x^2 over [0,2]x[0,1]x[0,1]
    assert v @ Mc @ v == pytest.approx(exact)
    assert abs(v @ Ml @ v - exact) > 1e-3 * exact


def test_masses_sum_to_areal_density_times_area(rng):
    X, F = grid(3, 2, size=(1.5, 0.8))
    mesh = SurfaceMesh(X, F)
    M = surface_lumped_mass(mesh, 0.3)
    assert sp.issparse(M) and M.shape == (mesh.n_dofs, mesh.n_dofs)
    assert (M - sp.diags(M.diagonal())).count_nonzero() == 0
    assert M.diagonal().sum() == pytest.approx(3 * 0.3 * 1.5 * 0.8)
    np.testing.assert_allclose(M.diagonal(), np.repeat(0.3 * mesh.vertex_areas, 3))
    rho = 0.1 + rng.random(mesh.n_faces)
    m = surface_vertex_masses(mesh, rho)
    assert m.sum() == pytest.approx(np.sum(rho * mesh.areas))
    with pytest.raises(ValueError, match="one value per triangle"):
        surface_vertex_masses(mesh, np.ones(3))
    with pytest.raises(ValueError, match="positive"):
        surface_lumped_mass(mesh, -1.0)


@pytest.mark.parametrize("bending", [False, True])
def test_element_mass_shares_are_bounded_by_vertex_masses(rng, bending):
    X, F = grid(3, 3)
    mesh = SurfaceMesh(X, F)
    E = _energy(rng, mesh, bending)
    rho = 0.1 + rng.random(mesh.n_faces)
    share = surface_element_mass(mesh, rho, springs=E.springs)
    assert share.shape == (E.n_springs,)
    assert np.all(share > 0)
    m = surface_vertex_masses(mesh, rho)
    summed = np.bincount(E.springs.ravel(), weights=np.repeat(share, 2), minlength=len(m))
    assert np.all(summed <= m * (1 + 1e-12))
    assert summed.sum() > 0.5 * m.sum()  # not a trivially small bound
    if not bending:
        np.testing.assert_array_equal(surface_element_mass(mesh, rho), share)


# --- the energy -----------------------------------------------------------------------
