import numpy as np
import pytest

from rigs import BlendShapeRig, FiniteDifferenceRig, LBSRig, Rig, affine_matrices, affine_params, lbs_deform


def test_blend_shapes_are_linear_and_J_is_the_basis():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(8, 3))
    D = rng.normal(size=(3, 8, 3))
    D[1, :4] = 0.0
    rig = BlendShapeRig(X, D)
    w = np.array([0.5, -1.0, 2.0])
    u = rig.displacement(w)
    np.testing.assert_allclose(u, np.einsum("k,knd->nd", w, D).ravel(), atol=1e-14)
    np.testing.assert_allclose(rig.positions(w), X + u.reshape(-1, 3))
    J = rig.jacobian()
    assert J.shape == (24, 3)
    np.testing.assert_allclose(J.toarray()[:, 1], D[1].ravel())
    np.testing.assert_array_equal(rig.displacement(rig.rest_params()), 0.0)
    with pytest.raises(ValueError, match=r"\(k, 8, 3\)"):
        BlendShapeRig(X, D[:, :5])
    assert isinstance(rig, Rig)


def test_finite_difference_rig_matches_analytic_lbs_jacobian():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(10, 3))
    W = rng.random((10, 2))
    W /= W.sum(axis=1, keepdims=True)
    lbs = LBSRig(X, W)
    p0 = affine_params(rng.normal(size=(2, 3, 4)) * 3.0)
    fd = FiniteDifferenceRig(lambda p: lbs_deform(X, W, affine_matrices(p)), X, p0)
    np.testing.assert_allclose(fd.jacobian().toarray(), lbs.J.toarray(), atol=1e-7)
    assert fd.jacobian() is fd.jacobian()  # cached at p0
    np.testing.assert_allclose(fd.displacement(p0), lbs.displacement(p0), atol=1e-12)
    assert isinstance(fd, Rig) and isinstance(lbs, Rig)


def test_finite_difference_rig_of_a_nonlinear_rig():
    # a twist about z by angle p[0]: J at p is the derivative of the rotation
    X = np.random.default_rng(2).normal(size=(6, 3))

    def twist(p):
        c, s = np.cos(p[0]), np.sin(p[0])
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        return X @ R.T

    rig = FiniteDifferenceRig(twist, X, np.array([0.0]))
    a = 0.7
    dR = np.array([[-np.sin(a), -np.cos(a), 0], [np.cos(a), -np.sin(a), 0], [0, 0, 0]])
    np.testing.assert_allclose(rig.jacobian(np.array([a])).toarray()[:, 0], (X @ dR.T).ravel(), atol=1e-8)
    with pytest.raises(ValueError, match="1 parameters"):
        rig.displacement(np.zeros(2))
