"""Shape-function gradients and the deformation-gradient operator, against finite
differences and affine maps."""

import numpy as np
import pytest

from secondary.mesh import (deformation_gradient_operator, deformation_gradients,
                            edge_matrix_inverses, shape_gradients, signed_volumes)
from tests.conftest import box_tets

FD_STEP = 1e-6
FD_RTOL = 1e-7


def _jittered_box(rng):
    X, T = box_tets(2, 2, 1, size=(1.0, 1.5, 0.7))
    return X + 0.08 * rng.uniform(-1, 1, X.shape), T


def _barycentric(C, p):
    """Barycentric coordinates (4,) of point p in the tet with corners C (4, 3)."""
    M = np.vstack([C.T, np.ones(4)])
    return np.linalg.solve(M, np.append(p, 1.0))


def test_gradients_match_finite_differences_of_the_barycentric_coordinates(rng):
    X, T = _jittered_box(rng)
    assert np.all(signed_volumes(X, T) > 0)
    G = shape_gradients(X, T)
    assert G.shape == (len(T), 4, 3)
    for e in rng.choice(len(T), size=6, replace=False):
        C = X[T[e]]
        p = C.mean(axis=0)
        fd = np.column_stack([(_barycentric(C, p + FD_STEP * d) - _barycentric(C, p - FD_STEP * d))
                              / (2 * FD_STEP) for d in np.eye(3)])  # (4, 3)
        np.testing.assert_allclose(G[e], fd, rtol=FD_RTOL, atol=FD_RTOL * np.abs(G[e]).max())


def test_gradients_sum_to_zero_and_reproduce_the_identity(rng):
    X, T = _jittered_box(rng)
    G = shape_gradients(X, T)
    np.testing.assert_allclose(G.sum(axis=1), 0.0, atol=1e-12 * np.abs(G).max())
    # sum_a x_a (x) grad(phi_a) = I: the rest shape has F = I
    np.testing.assert_allclose(np.einsum("tai,taj->tij", X[T], G), np.broadcast_to(np.eye(3), (len(T), 3, 3)),
                               atol=1e-12)
    Dinv = edge_matrix_inverses(X, T)
    P = X[T]
    D = np.transpose(P[:, 1:] - P[:, :1], (0, 2, 1))
    np.testing.assert_allclose(D @ Dinv, np.broadcast_to(np.eye(3), D.shape), atol=1e-12)
    np.testing.assert_array_equal(shape_gradients(X, T, edge_inverses=Dinv), G)


def test_deformation_gradients_of_an_affine_map_and_the_operator(rng):
    X, T = _jittered_box(rng)
    G = shape_gradients(X, T)
    A = rng.normal(size=(3, 3))
    x = X @ A.T + rng.normal(size=3)
    F = deformation_gradients(x, T, G)
    np.testing.assert_allclose(F, np.broadcast_to(A, F.shape), atol=1e-12)
    B = deformation_gradient_operator(T, G, len(X))
    assert B.shape == (9 * len(T), 3 * len(X)) and B.format == "csr"
    np.testing.assert_allclose((B @ x.ravel()).reshape(-1, 3, 3), F, atol=1e-12)
    # F is linear in x, so B is its Jacobian: compare with finite differences
    u = rng.normal(size=x.shape)
    fd = (deformation_gradients(x + FD_STEP * u, T, G) - deformation_gradients(x - FD_STEP * u, T, G)) \
        / (2 * FD_STEP)
    np.testing.assert_allclose((B @ u.ravel()).reshape(-1, 3, 3), fd, rtol=1e-6, atol=1e-8)


def test_singular_tets_raise():
    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]])
    with pytest.raises(np.linalg.LinAlgError):
        shape_gradients(X, np.array([[0, 1, 2, 3]]))
