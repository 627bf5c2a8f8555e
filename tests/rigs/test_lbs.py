import numpy as np
import pytest
import scipy.sparse as sp

from rigs import LBSRig, affine_matrices, affine_params, identity_transforms, lbs_deform, lbs_jacobian


def _random_rig(rng, n=12, m=3):
    X = rng.normal(size=(n, 3))
    W = rng.random((n, m))
    W[0, 1] = 0.0  # an exact zero must not break anything
    W /= W.sum(axis=1, keepdims=True)
    A = rng.normal(size=(m, 3, 4))
    return X, W, A


def test_param_layout_is_row_major_per_handle():
    A = np.arange(24, dtype=float).reshape(2, 3, 4)
    p = affine_params(A)
    for i in range(2):
        for r in range(3):
            for c in range(4):
                assert p[12 * i + 4 * r + c] == A[i, r, c]
    np.testing.assert_array_equal(affine_matrices(p), A)


def test_jacobian_matches_finite_differences_of_lbs_deform():
    rng = np.random.default_rng(0)
    X, W, A = _random_rig(rng)
    J = lbs_jacobian(X, W)
    assert sp.isspmatrix_csr(J) and J.shape == (3 * 12, 12 * 3)
    p = affine_params(A)
    h = 1e-6
    fd = np.empty(J.shape)
    for k in range(p.size):
        e = np.zeros_like(p)
        e[k] = h
        fd[:, k] = (
            lbs_deform(X, W, affine_matrices(p + e)) - lbs_deform(X, W, affine_matrices(p - e))
        ).ravel() / (2 * h)
    np.testing.assert_allclose(J.toarray(), fd, atol=1e-8)


def test_J_times_p_reproduces_lbs_deform():
    rng = np.random.default_rng(1)
    X, W, A = _random_rig(rng, n=30, m=4)
    x = lbs_deform(X, W, A)
    np.testing.assert_allclose((lbs_jacobian(X, W) @ affine_params(A)).reshape(-1, 3), x, atol=1e-12)
    # and against a plain loop over the definition
    Xh = np.hstack([X, np.ones((30, 1))])
    ref = np.array([sum(W[j, i] * A[i] @ Xh[j] for i in range(4)) for j in range(30)])
    np.testing.assert_allclose(x, ref, atol=1e-12)


def test_identity_transforms_give_zero_displacement():
    rng = np.random.default_rng(2)
    X, W, _ = _random_rig(rng)
    rig = LBSRig(X, W)
    p = rig.rest_params()
    np.testing.assert_array_equal(p, affine_params(identity_transforms(3)))
    assert np.max(np.abs(rig.displacement(p))) < 1e-14
    assert rig.jacobian() is rig.J
    assert rig.jacobian(p).shape == (36, 36)


def test_rigid_motion_of_all_handles_moves_shape_rigidly():
    rng = np.random.default_rng(3)
    X, W, _ = _random_rig(rng)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    t = rng.normal(size=3)
    A = np.repeat(np.hstack([Q, t[:, None]])[None], 3, axis=0)
    rig = LBSRig(X, W)
    np.testing.assert_allclose(rig.positions(affine_params(A)), X @ Q.T + t, atol=1e-12)


def test_shape_errors_say_what_disagrees():
    rng = np.random.default_rng(4)
    X, W, A = _random_rig(rng)
    with pytest.raises(ValueError, match="W has 11 rows but X has 12 vertices"):
        lbs_jacobian(X, W[:-1])
    with pytest.raises(ValueError, match="A has 2 transforms but W has 3 handles"):
        lbs_deform(X, W, A[:2])
    Wn = W.copy()
    Wn[3, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        LBSRig(X, Wn)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        lbs_jacobian(X[:, :2], W)
    with pytest.raises(ValueError, match="3 handles"):
        LBSRig(X, W).displacement(np.zeros(12))
