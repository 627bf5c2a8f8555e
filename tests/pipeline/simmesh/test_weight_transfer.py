"""Skinning weights carried onto the sim vertices (and the block CG behind them)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from pipeline.errors import InputError
from pipeline.simmesh import transfer_weights, voxel_tet_mesh


@pytest.mark.parametrize("use_tets", [False, True])
def test_transfer_weights(use_tets):
    s = trimesh.creation.icosphere(subdivisions=3)
    P = np.asarray(s.vertices)
    X, T = voxel_tet_mesh(P, s.faces, 12)
    # three smooth weights of height
    z = (P[:, 2] + 1) / 2
    Wr = np.column_stack([(1 - z) ** 2, 2 * z * (1 - z), z**2])
    W = transfer_weights(P, Wr, X, T=T if use_tets else None)
    assert W.shape == (len(X), 3)
    assert W.min() >= 0
    assert np.allclose(W.sum(axis=1), 1.0, atol=1e-12)
    # weights stay close to the same function of height on the sim vertices
    zx = np.clip((X[:, 2] + 1) / 2, 0, 1)
    Wx = np.column_stack([(1 - zx) ** 2, 2 * zx * (1 - zx), zx**2])
    err = np.abs(W - Wx).max(axis=1)
    near = np.linalg.norm(X, axis=1) > 0.8
    assert err[near].max() < 0.25
    if use_tets:  # the harmonic extension also fills the inside smoothly
        assert err.max() < 0.25
    # a weight that is 1 everywhere stays 1
    W1 = transfer_weights(P, np.ones((len(P), 1)), X, T=T if use_tets else None)
    assert np.allclose(W1, 1.0)


@pytest.mark.parametrize("use_tets", [False, True])
def test_transfer_weights_do_not_depend_on_the_units(use_tets):
    """A subdivided box (render points equally near many sim vertices) in metres and in
    millimetres gives the same weights: ties are broken by index, not by rounding."""
    box = trimesh.creation.box(extents=(2.0, 0.5, 0.5))
    v, f = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.25)
    P = np.asarray(v, float)
    s = np.clip((P[:, 0] + 0.3) / 0.6, 0.0, 1.0)
    Wr = np.column_stack([1 - s, s])
    X, T = voxel_tet_mesh(P, f, 10)
    Xmm, Tmm = voxel_tet_mesh(P * 1e-3, f, 10)  # the lattice of the body in millimetres
    np.testing.assert_array_equal(Tmm, T)
    W = transfer_weights(P, Wr, X, T=T if use_tets else None)
    Wmm = transfer_weights(P * 1e-3, Wr, Xmm, T=T if use_tets else None)
    np.testing.assert_allclose(Wmm, W, rtol=0, atol=1e-12)


def test_transfer_weights_clips_and_checks():
    P = np.random.default_rng(0).normal(size=(30, 3))
    X = np.random.default_rng(1).normal(size=(10, 3))
    Wr = np.column_stack([np.full(30, 1.2), np.full(30, -0.2)])
    W = transfer_weights(P, Wr, X)
    assert W.min() >= 0 and np.allclose(W.sum(axis=1), 1.0)
    with pytest.raises(InputError, match="shape"):
        transfer_weights(P, Wr[:5], X)
    with pytest.raises(InputError, match="zero total weight"):
        transfer_weights(P, np.zeros((30, 2)), X)


# --------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------

# a unit cube as five tets around the corner tet (0, 3, 5, 6) (1-based in the files)
CUBE_X = np.array(
    [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]],
    dtype=float,
)
CUBE_T = np.array(
    [[0, 1, 3, 5], [0, 3, 2, 6], [0, 5, 4, 6], [3, 6, 5, 7], [0, 3, 6, 5]], dtype=np.int64
)


def test_block_cg_solves_each_column_like_a_direct_solve(rng):
    import scipy.sparse as sp

    from pipeline.simmesh.block_cg import block_cg

    # a 1D Laplacian with a mass shift: SPD, badly enough conditioned to need iterations
    n = 200
    A = (sp.diags([-np.ones(n - 1), 2.02 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1])).tocsr()
    B = rng.normal(size=(n, 3))
    B[:, 2] = 0.0  # a zero right-hand side stays at its zero guess
    X = block_cg(A, B, np.zeros((n, 3)), rtol=1e-12)
    exact = np.linalg.solve(A.toarray(), B)
    np.testing.assert_allclose(X, exact, rtol=0, atol=1e-9 * np.abs(exact).max())
    assert np.all(X[:, 2] == 0.0)
    # an exact initial guess is returned as it is
    np.testing.assert_array_equal(block_cg(A, A @ exact, exact.copy()), exact)
