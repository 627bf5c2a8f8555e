"""Tests of pipeline.demo.character: the demo character's surface, skeleton, weights and motion."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from pipeline.demo.character import DemoCharacter, build_demo_character, compose_world_transforms


@pytest.fixture(scope="module")
def char() -> DemoCharacter:
    return build_demo_character()


def lbs(char: DemoCharacter, world: np.ndarray) -> np.ndarray:
    """Linear blend skinning of the rest points with world joint transforms (m, 4, 4)."""
    P = np.c_[char.points, np.ones(len(char.points))]
    skin = np.linalg.inv(char.bind_transforms) @ world  # (m, 4, 4), row-vector convention
    out = np.zeros_like(P)
    for k in range(char.joint_indices.shape[1]):
        M = skin[char.joint_indices[:, k]]  # (r, 4, 4)
        out += char.joint_weights[:, k, None] * np.einsum("ri,rij->rj", P, M)
    return out[:, :3]


def test_shapes_and_types(char):
    r = len(char.points)
    F = char.frames[1] - char.frames[0] + 1
    m = len(char.joint_names)
    assert char.points.shape == (r, 3) and char.points.dtype == np.float64
    assert 1000 <= r <= 3000
    assert np.all(char.face_vertex_counts == 3)
    assert char.face_vertex_indices.shape == (3 * len(char.face_vertex_counts),)
    assert char.faces.shape == (len(char.face_vertex_counts), 3)
    assert char.face_vertex_indices.min() == 0 and char.face_vertex_indices.max() == r - 1
    assert char.parents.shape == (m,)
    assert char.bind_transforms.shape == (m, 4, 4)
    assert char.rest_transforms.shape == (m, 4, 4)
    assert char.local_transforms.shape == (F, m, 4, 4)
    assert char.joint_indices.shape == char.joint_weights.shape
    assert char.joint_indices.shape[0] == r
    assert char.frames == (1, 48) and char.fps == 24
    assert char.times.tolist() == list(range(1, 49))
    assert char.meters_per_unit == 1.0 and char.up_axis == "Y"


def test_immutable(char):
    with pytest.raises(dataclasses.FrozenInstanceError):
        char.fps = 30
    with pytest.raises(ValueError):
        char.points[0, 0] = 1.0
    with pytest.raises(ValueError):
        char.local_transforms[0, 0, 0, 0] = 2.0


def test_deterministic(char):
    again = build_demo_character()
    assert np.array_equal(again.points, char.points)
    assert np.array_equal(again.local_transforms, char.local_transforms)


def test_surface_closed_oriented_and_sized(char):
    mesh = trimesh.Trimesh(char.points, char.faces, process=False)
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.volume > 0, "outward normals"
    assert mesh.euler_number == 2, "one closed sphere-like surface"
    lo, hi = char.points.min(axis=0), char.points.max(axis=0)
    assert lo[1] == pytest.approx(0.0, abs=1e-12), "stands on the ground"
    height = hi[1] - lo[1]
    assert 0.3 <= height <= 0.6, "meters, Y up"
    assert height > hi[2] - lo[2], "Y up: taller than deep"
    assert len(np.unique(char.faces, axis=0)) == len(char.faces)
    assert mesh.area_faces.min() > 1e-8, "no degenerate triangles"


def test_skeleton_paths(char):
    assert char.joint_names[0] == "root"
    assert char.parents[0] == -1
    for j in range(1, len(char.joint_names)):
        p = char.parents[j]
        assert 0 <= p < j, "parents before children"
        assert char.joint_names[j].rsplit("/", 1)[0] == char.joint_names[p]
    assert 3 <= len(char.joint_names) <= 5


def test_weights(char):
    W, idx = char.joint_weights, char.joint_indices
    assert W.min() >= 0
    assert np.allclose(W.sum(axis=1), 1.0, atol=1e-12)
    assert idx.min() >= 0 and idx.max() < len(char.joint_names)
    # the ears (everything above the top of the head) are flesh of the head
    head = char.joint_names.index("root/body/head")
    top = char.points[:, 1] > 0.32
    assert np.count_nonzero(top) > 100
    w_head = np.where(idx[top] == head, W[top], 0.0).sum(axis=1)
    assert w_head.min() > 0.99


def test_transforms_rigid(char):
    mats = np.concatenate([char.bind_transforms, char.rest_transforms,
                           char.local_transforms.reshape(-1, 4, 4),
                           char.world_transforms().reshape(-1, 4, 4)])
    R = mats[:, :3, :3]
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0, atol=1e-12)
    assert np.allclose(mats[:, :3, 3], 0.0), "row-vector convention: last column 0 0 0 1"
    assert np.allclose(mats[:, 3, 3], 1.0)


def test_bind_pose_is_frame_one(char):
    assert np.allclose(char.local_transforms[0], char.rest_transforms)
    world = char.world_transforms()
    assert np.allclose(world[0], char.bind_transforms, atol=1e-14)
    assert np.allclose(lbs(char, world[0]), char.points, atol=1e-12)


def test_world_composition_convention(char):
    # world = local @ parent_world, row vectors: a child's origin is its local translation
    # carried by the parent's world transform
    world = char.world_transforms()
    f = 17
    for j, p in enumerate(char.parents):
        if p < 0:
            continue
        origin = np.r_[char.local_transforms[f, j, 3, :3], 1.0] @ world[f, p]
        assert np.allclose(origin[:3], world[f, j, 3, :3])
    assert np.allclose(compose_world_transforms(char.local_transforms, char.parents), world)


def joint_speeds(char):
    pos = char.world_transforms()[:, :, 3, :3]
    return np.linalg.norm(np.diff(pos, axis=0), axis=2) * char.fps  # (F-1, m), m/s


def test_motion_is_fast_then_stops(char):
    v = joint_speeds(char)
    assert v.max() >= 1.0, "a fast move: at least 1 m/s"
    # a hard stop: the root goes from full speed to rest in one frame
    root = v[:, 0]
    assert np.any((root[:-1] > 1.0) & (root[1:] == 0.0))
    # a full stop well before the end, so that the secondary motion plays out
    L = char.local_transforms
    moving = np.flatnonzero(np.any(np.abs(np.diff(L, axis=0)) > 0, axis=(1, 2, 3)))
    last_move = int(moving.max()) + 1  # index of the last frame that differs from before
    still = len(L) - 1 - last_move
    assert still >= 12, f"only {still} still frames at the end"
    assert np.all(L[last_move:] == L[-1])
    # and it starts still: a hold before the anticipation
    assert np.all(L[:3] == L[0])


def test_anticipation_before_the_hop(char):
    root_y = char.world_transforms()[:, :, 3, 1]
    body = char.joint_names.index("root/body")
    hop = np.flatnonzero(root_y[:, 0] > 1e-9)
    crouch = np.flatnonzero(root_y[:, body] < root_y[0, body] - 0.01)
    assert crouch.size and hop.size
    assert crouch.min() < hop.min(), "the body crouches before the root leaves the ground"


def test_skinned_surface_stays_sane(char):
    world = char.world_transforms()
    rest = trimesh.Trimesh(char.points, char.faces, process=False)
    e = rest.edges_unique
    rest_len = np.linalg.norm(char.points[e[:, 0]] - char.points[e[:, 1]], axis=1)
    for f in range(len(world)):
        Q = lbs(char, world[f])
        assert np.all(np.isfinite(Q))
        ratio = np.linalg.norm(Q[e[:, 0]] - Q[e[:, 1]], axis=1) / rest_len
        assert 0.6 < ratio.min() and ratio.max() < 1.5, f"frame {f + 1}: edges {ratio.min()}"
        vol = trimesh.Trimesh(Q, char.faces, process=False).volume
        # linear blend skinning loses some volume in the crouch and the landing squash
        assert abs(vol / rest.volume - 1.0) < 0.15, f"frame {f + 1}: volume {vol}"
        assert Q[:, 1].min() > -0.03, "does not sink into the ground"
    # it travelled: forward, and turned
    Q = lbs(char, world[-1])
    assert Q.mean(axis=0)[2] - char.points.mean(axis=0)[2] > 0.2


def test_demo_surface_voxelises():
    from pipeline.simmesh import embed, voxel_tet_mesh

    char = build_demo_character()
    X, T = voxel_tet_mesh(char.points, char.faces, 20)
    emb = embed(X, T, char.points)
    assert np.all(emb.distance == 0)
    assert np.abs(emb.matrix @ X - char.points).max() < 1e-12
