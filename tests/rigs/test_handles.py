import numpy as np

from rigs import PointHandles, axis_angle_matrix, euler_about_frame, euler_to_matrix, rotation_about_point


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_euler_is_rz_ry_rx():
    e = np.array([0.3, -1.1, 2.0])
    np.testing.assert_allclose(euler_to_matrix(e), _rz(e[2]) @ _ry(e[1]) @ _rx(e[0]), atol=1e-14)
    batch = euler_to_matrix(np.stack([e, -e]))
    np.testing.assert_allclose(batch[1], _rz(-e[2]) @ _ry(-e[1]) @ _rx(-e[0]), atol=1e-14)


def test_euler_about_a_frame_conjugates():
    # rotations about the columns of F equal F @ R(e) @ F^T
    F = euler_to_matrix([0.4, 0.2, -0.7])
    e = np.array([0.5, -0.3, 1.2])
    np.testing.assert_allclose(euler_about_frame(e, F), F @ euler_to_matrix(e) @ F.T, atol=1e-14)


def test_axis_angle_is_a_rotation_about_the_axis():
    axis = np.array([1.0, 2.0, -0.5])
    R = axis_angle_matrix(axis, 0.8)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert np.isclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(R @ axis, axis, atol=1e-14)
    np.testing.assert_allclose(axis_angle_matrix([0, 0, 1], np.pi / 2), _rz(np.pi / 2), atol=1e-14)


def test_rotation_about_point_keeps_the_pivot():
    R = euler_to_matrix([0.1, 0.2, 0.3])
    c = np.array([1.0, -2.0, 0.5])
    A = rotation_about_point(R, c)
    np.testing.assert_allclose(A[:, :3] @ c + A[:, 3], c, atol=1e-14)
    d = np.array([0.0, 1.0, 0.0])
    A = rotation_about_point(R, c, d)
    np.testing.assert_allclose(A[:, :3] @ c + A[:, 3], c + d, atol=1e-14)


def test_point_handles_transforms_over_frames():
    C = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    h = PointHandles(C)
    assert h.transforms().shape == (2, 3, 4)
    R = euler_to_matrix(np.random.default_rng(0).normal(size=(5, 2, 3)))
    d = np.random.default_rng(1).normal(size=(5, 2, 3))
    A = h.transforms(R, d)
    assert A.shape == (5, 2, 3, 4)
    moved = np.einsum("fmij,mj->fmi", A[..., :3], C) + A[..., 3]
    np.testing.assert_allclose(moved, C + d, atol=1e-13)
    np.testing.assert_allclose(h.transforms(translations=d)[..., :3], np.broadcast_to(np.eye(3), (5, 2, 3, 3)))
