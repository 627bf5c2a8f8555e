import itertools

import numpy as np
import pytest

from rigs import (
    bounded_biharmonic_weights,
    harmonic_weights,
    lumped_mass,
    nearest_vertices,
    tet_laplacian,
)


def grid_tets(nx, ny, nz, size=(1.0, 1.0, 1.0), jitter=0.0, seed=0):
    """A box of nx*ny*nz cubes, each split into 6 positively oriented tets (Kuhn)."""
    xs = [np.linspace(0, s, k + 1) for s, k in zip(size, (nx, ny, nz))]
    X = np.stack(np.meshgrid(*xs, indexing="ij"), axis=-1).reshape(-1, 3)
    if jitter:
        h = min(s / k for s, k in zip(size, (nx, ny, nz)))
        X = X + jitter * h * np.random.default_rng(seed).uniform(-1, 1, X.shape)

    def vid(i, j, k):
        return (i * (ny + 1) + j) * (nz + 1) + k

    T = []
    for i, j, k in itertools.product(range(nx), range(ny), range(nz)):
        for perm in itertools.permutations(range(3)):
            v = np.array([i, j, k])
            tet = [vid(*v)]
            for axis in perm:
                v = v.copy()
                v[axis] += 1
                tet.append(vid(*v))
            T.append(tet)
    T = np.array(T)
    P = X[T]
    det = np.linalg.det(np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]], axis=-1))
    T[det < 0] = T[det < 0][:, [1, 0, 2, 3]]
    return X, T


def test_tet_laplacian_is_symmetric_psd_and_kills_linear_functions():
    X, T = grid_tets(3, 3, 3, jitter=0.2)
    K = tet_laplacian(X, T)
    Kd = K.toarray()
    np.testing.assert_allclose(Kd, Kd.T, atol=1e-14)
    np.testing.assert_allclose(Kd.sum(axis=1), 0, atol=1e-12)
    assert np.linalg.eigvalsh(Kd).min() > -1e-10
    # energy of a linear function is |a|^2 * volume
    a = np.array([1.0, -2.0, 0.5])
    f = X @ a
    assert np.isclose(f @ K @ f, a @ a * lumped_mass(X, T).sum())
    # and it is discrete harmonic at interior vertices
    # on the unjittered grid
    X0, T0 = grid_tets(3, 3, 3)
    interior = np.all((X0 > 1e-9) & (X0 < 1 - 1e-9), axis=1)
    assert interior.any()
    np.testing.assert_allclose((tet_laplacian(X0, T0) @ (X0 @ a))[interior], 0, atol=1e-12)


def _bar_handles(X, axis=0):
    lo = np.flatnonzero(X[:, axis] < 1e-9)
    hi = np.flatnonzero(X[:, axis] > X[:, axis].max() - 1e-9)
    return [lo, hi]


def test_harmonic_weights_partition_bounds_and_dirichlet():
    X, T = grid_tets(6, 2, 2, size=(3.0, 1.0, 1.0), jitter=0.15)
    mid = np.flatnonzero(np.linalg.norm(X - [1.5, 0.5, 0.5], axis=1) < 0.35)
    handles = _bar_handles(X) + [mid]
    W = harmonic_weights(X, T, handles)
    assert W.shape == (X.shape[0], 3)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    assert W.min() > -1e-3 and W.max() < 1 + 1e-3
    for i, idx in enumerate(handles):
        np.testing.assert_array_equal(W[idx, i], 1.0)
        for j in range(3):
            if j != i:
                np.testing.assert_array_equal(W[idx, j], 0.0)


def test_harmonic_weights_on_a_bar_are_linear():
    X, T = grid_tets(6, 2, 2, size=(3.0, 1.0, 1.0))
    W = harmonic_weights(X, T, _bar_handles(X))
    np.testing.assert_allclose(W[:, 1], X[:, 0] / 3.0, atol=1e-10)


def test_harmonic_weights_bad_handles():
    X, T = grid_tets(2, 2, 2)
    with pytest.raises(ValueError, match="shares 1 vertices"):
        harmonic_weights(X, T, [np.array([0, 1]), np.array([1, 5])])
    with pytest.raises(ValueError, match="no vertices"):
        harmonic_weights(X, T, [np.array([0]), np.array([], dtype=int)])
    # a second, disconnected box without handles
    X2 = np.vstack([X, X + 5.0])
    T2 = np.vstack([T, T + X.shape[0]])
    with pytest.raises(ValueError, match="without any handle"):
        harmonic_weights(X2, T2, [np.array([0]), np.array([3])])


def test_bounded_biharmonic_weights():
    X, T = grid_tets(6, 2, 2, size=(3.0, 1.0, 1.0), jitter=0.1)
    mid = np.flatnonzero(np.linalg.norm(X - [1.5, 0.5, 0.5], axis=1) < 0.35)
    handles = _bar_handles(X) + [mid]
    W = bounded_biharmonic_weights(X, T, handles)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    assert W.min() >= 0.0 and W.max() <= 1.0
    for i, idx in enumerate(handles):
        np.testing.assert_allclose(W[idx, i], 1.0)
    # the unnormalised weights are the box-constrained minimisers: smooth and bounded
    Wu = bounded_biharmonic_weights(X, T, handles, normalize=False)
    assert Wu.min() >= 0.0 and Wu.max() <= 1.0
    assert Wu.min() == 0.0  # the bounds are active: the unconstrained minimiser overshoots
    # the quasi-Newton fallback (active set cut short) reaches the same minimiser
    Wf = bounded_biharmonic_weights(X, T, handles, normalize=False, max_iter=1)
    np.testing.assert_allclose(Wf, Wu, atol=1e-4)


def test_nearest_vertices_regions():
    X, _ = grid_tets(4, 1, 1, size=(4.0, 1.0, 1.0))
    regions = nearest_vertices(X, np.array([[0.0, 0.0, 0.0], [4.0, 1.0, 1.0], [2.0, 0.5, 0.5]]), 1.1)
    assert set(regions[0]) == {i for i in range(len(X)) if np.linalg.norm(X[i]) <= 1.1}
    # the middle point reaches no vertex within 0.1: it gets its nearest one
    regions = nearest_vertices(X, np.array([[0.0, 0.0, 0.0], [2.0, 0.5, 0.5]]), 0.1)
    assert regions[0].tolist() == [0] and regions[1].size == 1
    assert np.linalg.norm(X[regions[1][0]] - [2.0, 0.5, 0.5]) == pytest.approx(np.sqrt(0.5))
    # overlapping balls are split by nearest point
    regions = nearest_vertices(X, np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]), 1.5)
    assert not set(regions[0]) & set(regions[1])
