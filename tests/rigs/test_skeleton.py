import numpy as np
import pytest

from rigs import (
    Skeleton,
    bone_forward_kinematics,
    directed_edge_parents,
    euler_to_matrix,
    forward_kinematics,
    lbs_deform,
)


def _rt(R, t):
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = t
    return M


def _random_local(rng, m):
    return np.array([_rt(euler_to_matrix(rng.normal(size=3)), rng.normal(size=3)) for _ in range(m)])


def test_forward_kinematics_of_a_chain_is_the_product():
    rng = np.random.default_rng(0)
    L = _random_local(rng, 4)
    world = forward_kinematics(np.array([-1, 0, 1, 2]), L)
    np.testing.assert_allclose(world[0], L[0])
    np.testing.assert_allclose(world[1], L[0] @ L[1])
    np.testing.assert_allclose(world[3], L[0] @ L[1] @ L[2] @ L[3], atol=1e-12)


def test_forward_kinematics_any_joint_order_and_frames():
    rng = np.random.default_rng(1)
    # tree: 3 is the root, 1 and 0 hang off it, 2 hangs off 0
    parents = np.array([3, 3, 0, -1])
    L = _random_local(rng, 4)
    world = forward_kinematics(parents, L)
    np.testing.assert_allclose(world[2], L[3] @ L[0] @ L[2], atol=1e-12)
    np.testing.assert_allclose(world[1], L[3] @ L[1], atol=1e-12)
    frames = np.stack([L, _random_local(rng, 4)])
    wf = forward_kinematics(parents, frames)
    np.testing.assert_allclose(wf[0], world)
    np.testing.assert_allclose(wf[1, 2], frames[1, 3] @ frames[1, 0] @ frames[1, 2], atol=1e-12)


def test_forward_kinematics_rejects_cycles_and_bad_parents():
    L = np.tile(np.eye(4), (3, 1, 1))
    with pytest.raises(ValueError, match="cycle"):
        forward_kinematics(np.array([1, 2, 0]), L)
    with pytest.raises(ValueError, match="outside"):
        forward_kinematics(np.array([-1, 5, 0]), L)


def test_skinning_transforms_identity_at_bind_and_rigid_per_joint():
    rng = np.random.default_rng(2)
    parents = np.array([-1, 0, 1])
    rest = _random_local(rng, 3)
    skel = Skeleton.from_local_rest(parents, ["hip", "knee", "ankle"], rest)
    A = skel.skinning_transforms(skel.world_transforms(rest))
    np.testing.assert_allclose(A, np.tile(np.eye(4)[:3], (3, 1, 1)), atol=1e-12)
    # bend the knee: a vertex bound only to the ankle follows the ankle's world motion
    posed = rest.copy()
    posed[1] = posed[1] @ _rt(euler_to_matrix([0.3, -0.2, 0.5]), [0.1, 0, 0])
    world = skel.world_transforms(posed)
    A = skel.skinning_transforms(world)
    X = rng.normal(size=(5, 3))
    W = np.tile([0.0, 0.0, 1.0], (5, 1))
    x = lbs_deform(X, W, A)
    Xh = np.hstack([X, np.ones((5, 1))])
    ref = (world[2] @ np.linalg.inv(skel.bind[2]) @ Xh.T).T[:, :3]
    np.testing.assert_allclose(x, ref, atol=1e-12)
    with pytest.raises(ValueError, match="names"):
        Skeleton(parents, ["a"], skel.bind)


def test_directed_edge_parents_like_libigl():
    # joints 0 -> 1 -> 2, 0 -> 3 -> 4, 1 -> 5
    BE = np.array([[0, 1], [1, 2], [0, 3], [3, 4], [1, 5]])
    np.testing.assert_array_equal(directed_edge_parents(BE), [-1, 0, -1, 2, 0])
    assert directed_edge_parents(np.zeros((0, 2), dtype=int)).shape == (0,)


def _libigl_fk(C, BE, P, dQ, dT):
    """A direct transcription of igl::forward_kinematics's recursion."""
    b = len(BE)
    vQ, vT, done = [None] * b, [None] * b, [False] * b

    def helper(e):
        if done[e]:
            return
        r = C[BE[e, 0]]
        if P[e] < 0:
            vQ[e] = dQ[e]
            vT[e] = r - dQ[e] @ r + dT[e]
        else:
            p = P[e]
            helper(p)
            vQ[e] = vQ[p] @ dQ[e]
            vT[e] = vT[p] - vQ[e] @ r + vQ[p] @ (r + dT[e])
        done[e] = True

    for e in range(b):
        helper(e)
    return np.array(vQ), np.array(vT)


def test_bone_fk_root_rotation_keeps_its_base_fixed_and_joints_connected():
    rng = np.random.default_rng(3)
    C = rng.normal(size=(6, 3))
    BE = np.array([[0, 1], [1, 2], [0, 3], [3, 4], [1, 5]])
    P = directed_edge_parents(BE)
    dQ = euler_to_matrix(rng.normal(size=(5, 3)))
    R, t = bone_forward_kinematics(C, BE, P, dQ)
    for b in np.flatnonzero(P < 0):
        c = C[BE[b, 0]]
        np.testing.assert_allclose(R[b] @ c + t[b], c, atol=1e-12)
    # a child's base joint moves with its parent (the skeleton stays connected)
    for b in np.flatnonzero(P >= 0):
        c = C[BE[b, 0]]
        p = P[b]
        np.testing.assert_allclose(R[b] @ c + t[b], R[p] @ c + t[p], atol=1e-12)
    # and with translations, exactly libigl's recursion
    dT = rng.normal(size=(5, 3))
    R, t = bone_forward_kinematics(C, BE, P, dQ, dT)
    Rr, tr = _libigl_fk(C, BE, P, dQ, dT)
    np.testing.assert_allclose(R, Rr, atol=1e-12)
    np.testing.assert_allclose(t, tr, atol=1e-12)
    for b in np.flatnonzero(P < 0):
        c = C[BE[b, 0]]
        np.testing.assert_allclose(R[b] @ c + t[b], c + dT[b], atol=1e-12)


def test_bone_fk_identity_gives_identity():
    C = np.random.default_rng(4).normal(size=(3, 3))
    BE = np.array([[0, 1], [1, 2]])
    R, t = bone_forward_kinematics(C, BE, directed_edge_parents(BE), np.tile(np.eye(3), (2, 1, 1)))
    np.testing.assert_allclose(R, np.tile(np.eye(3), (2, 1, 1)))
    np.testing.assert_allclose(t, 0, atol=1e-15)
