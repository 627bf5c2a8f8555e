"""Cotangent Laplacians of tets and triangles, and the edge graph Laplacian: symmetric,
positive semi-definite, constants in the null space, exact on linear functions."""

import numpy as np
import pytest

from secondary.mesh import (edge_graph_laplacian, signed_volumes, tet_laplacian,
                            triangle_areas, triangle_laplacian)
from tests.conftest import box_tets
from tests.secondary.surface_meshes import grid


def _interior(X):
    lo, hi = X.min(axis=0), X.max(axis=0)
    return np.all((X > lo + 1e-9) & (X < hi - 1e-9), axis=1)


def test_tet_laplacian_null_space_and_linear_precision(rng):
    X, T = box_tets(3, 3, 3)
    inner = _interior(X)
    assert inner.sum() == 8
    X = X.copy()
    X[inner] += 0.05 * rng.uniform(-1, 1, (inner.sum(), 3))  # irregular inside
    K = tet_laplacian(X, T)
    Kd = K.toarray()
    assert K.shape == (len(X), len(X)) and K.format == "csr"
    np.testing.assert_allclose(Kd, Kd.T, atol=1e-14)
    assert np.linalg.eigvalsh(Kd).min() > -1e-12
    np.testing.assert_allclose(K @ np.ones(len(X)), 0.0, atol=1e-12)
    a = np.array([0.7, -1.2, 0.4])
    f = X @ a + 0.3
    np.testing.assert_allclose((K @ f)[inner], 0.0, atol=1e-12)
    assert np.abs(K @ f).max() > 1e-2  # not trivially zero: the border rows carry the flux
    # Dirichlet energy of a linear function: |a|^2 * volume
    assert f @ K @ f == pytest.approx(a @ a * signed_volumes(X, T).sum())


def test_tet_laplacian_ignores_orientation_and_reuses_given_arrays():
    X, T = box_tets(2, 1, 1)
    K = tet_laplacian(X, T)
    np.testing.assert_allclose(tet_laplacian(X, T[:, [1, 0, 2, 3]]).toarray(), K.toarray(),
                               atol=1e-14)
    vol = signed_volumes(X, T)
    np.testing.assert_array_equal(tet_laplacian(X, T, volumes=2 * vol).toarray(),
                                  2 * K.toarray())


def test_triangle_laplacian_null_space_and_linear_precision(rng):
    X, F = grid(4, 4)
    X = X.copy()
    inner = _interior(X[:, :2])
    X[inner, :2] += 0.04 * rng.normal(size=(inner.sum(), 2))  # irregular, still flat
    K = triangle_laplacian(X, F)
    Kd = K.toarray()
    np.testing.assert_allclose(Kd, Kd.T, atol=1e-13)
    assert np.linalg.eigvalsh(Kd).min() > -1e-12
    np.testing.assert_allclose(K @ np.ones(len(X)), 0.0, atol=1e-12)
    a = np.array([1.1, -0.6, 0.0])
    f = X @ a - 2.0
    np.testing.assert_allclose((K @ f)[inner], 0.0, atol=1e-12)
    assert f @ K @ f == pytest.approx(a @ a * triangle_areas(X, F).sum())


def test_triangle_laplacian_is_the_cotangent_formula():
    # one triangle: K[a, b] = -cot(angle opposite edge ab) / 2 off the diagonal
    X = np.array([[0, 0, 0], [2, 0, 0], [0.5, 1.5, 0.0]])
    F = np.array([[0, 1, 2]])
    K = triangle_laplacian(X, F).toarray()

    def cot(at, p, q):
        u, v = X[p] - X[at], X[q] - X[at]
        return u @ v / np.linalg.norm(np.cross(u, v))

    assert K[0, 1] == pytest.approx(-0.5 * cot(2, 0, 1))
    assert K[1, 2] == pytest.approx(-0.5 * cot(0, 1, 2))
    assert K[0, 2] == pytest.approx(-0.5 * cot(1, 0, 2))


def test_edge_graph_laplacian_counts_the_tets_around_each_edge():
    X, T = box_tets(1, 1, 1)
    L, A = edge_graph_laplacian(T, len(X))
    Ad = A.toarray()
    np.testing.assert_array_equal(Ad, Ad.T)
    # the Kuhn split's long diagonal (corners 0 and 7) is in all six tets
    assert Ad[0, 7] == 6
    assert Ad[0, 1] == 2  # a cube edge in two of them
    np.testing.assert_allclose(L @ np.ones(len(X)), 0.0)
    assert np.linalg.eigvalsh(L.toarray()).min() > -1e-12
    np.testing.assert_array_equal(L.diagonal(), Ad.sum(axis=1))
