"""Vertex masses of tets and triangles: they sum to the mass, and the consistent mass
integrates linear fields exactly."""

import numpy as np
import pytest

from secondary.mesh import (signed_volumes, tet_consistent_mass, tet_vertex_masses,
                            triangle_areas, triangle_vertex_masses)
from tests.conftest import box_tets
from tests.secondary.surface_meshes import grid


def test_tet_vertex_masses_sum_to_the_volume(rng):
    X, T = box_tets(2, 2, 1, size=(2.0, 1.0, 0.5))
    X = X + 0.03 * rng.uniform(-1, 1, X.shape)
    vol = signed_volumes(X, T)
    m = tet_vertex_masses(X, T)
    assert m.shape == (len(X),) and np.all(m > 0)
    assert m.sum() == pytest.approx(vol.sum())
    rho = 500.0 + 100.0 * rng.random(len(T))
    assert tet_vertex_masses(X, T, rho).sum() == pytest.approx(np.sum(rho * vol))
    # each tet gives a quarter of its mass to each of its vertices
    one = tet_vertex_masses(X, T[:1], 3.0)
    np.testing.assert_allclose(one[T[0]], 3.0 * vol[0] / 4.0)
    assert np.count_nonzero(one) == 4  # vertices in no tet get 0
    # orientation does not matter
    np.testing.assert_allclose(tet_vertex_masses(X, T[:, [1, 0, 2, 3]]), m)


def test_consistent_mass_is_exact_on_linear_fields(rng):
    X, T = box_tets(2, 1, 1, size=(2.0, 1.0, 1.0))
    M = tet_consistent_mass(X, T, 500.0)
    assert M.shape == (len(X), len(X))
    np.testing.assert_allclose(M.toarray(), M.toarray().T)
    assert np.linalg.eigvalsh(M.toarray()).min() > 0
    one = np.ones(len(X))
    assert one @ M @ one == pytest.approx(500.0 * 2.0)  # the mass
    u = X[:, 0]
    assert u @ M @ u == pytest.approx(500.0 * 8.0 / 3.0)  # rho * integral of x^2
    # the lumped masses are its row sums
    np.testing.assert_allclose(np.asarray(M.sum(axis=1)).ravel(), tet_vertex_masses(X, T, 500.0))


def test_triangle_vertex_masses_sum_to_the_area(rng):
    X, F = grid(3, 2, size=(1.5, 0.8))
    m = triangle_vertex_masses(X, F)
    assert m.sum() == pytest.approx(1.5 * 0.8)
    rho = 0.1 + rng.random(len(F))
    assert triangle_vertex_masses(X, F, rho).sum() == pytest.approx(np.sum(rho * triangle_areas(X, F)))
    np.testing.assert_array_equal(triangle_vertex_masses(X, F, areas=triangle_areas(X, F)), m)
