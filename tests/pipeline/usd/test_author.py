"""Tests of pipeline.usd.author: SkelAsset -> write_skel_asset -> read_characters."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pxr import Sdf, Usd

from pipeline.errors import InputError
from pipeline.usd import (JointAnimation, SkelAsset, read_characters, stage_info,
                          write_augmented_layer, write_skel_asset)
from tests.pipeline.usd.helpers import rot_z, translate


def _bar(n_seg=4):
    """A box bar along +x from 0 to 2 with rings of 4 points, and its quads."""
    xs = np.linspace(0.0, 2.0, n_seg + 1)
    ring = np.array([[0, -0.1, -0.1], [0, 0.1, -0.1], [0, 0.1, 0.1], [0, -0.1, 0.1]])
    P = np.concatenate([ring + [x, 0, 0] for x in xs])
    quads = []
    for s in range(n_seg):
        for k in range(4):
            a, b = 4 * s + k, 4 * s + (k + 1) % 4
            quads.append([a, b, b + 4, a + 4])
    return P, np.full(len(quads), 4), np.array(quads).reshape(-1)


@pytest.mark.parametrize("method", ["classicLinear", "dualQuaternion"])
def test_skel_asset_round_trip(tmp_path, method):
    P, counts, indices = _bar()
    n = P.shape[0]
    bind = np.stack([np.eye(4), translate(1.0, 0, 0)])  # joint world (skel-space) bind poses
    w1 = np.clip(P[:, 0] - 0.5, 0.0, 1.0)
    JI = np.tile([0, 1], (n, 1))
    JW = np.stack([1 - w1, w1], axis=1)
    F = 5
    angles = np.linspace(0.0, 0.8, F)
    local = np.stack([np.stack([np.eye(4), rot_z(a) @ translate(1.0, 0, 0)]) for a in angles])
    root = translate(0.0, 2.0, 0.0)
    path = tmp_path / "bar.usda"
    asset = SkelAsset(
        joints=["a", "b"], joint_parents=[-1, 0], bind_transforms=bind, points=P,
        face_vertex_counts=counts, face_vertex_indices=indices, joint_indices=JI,
        joint_weights=JW,
        animation=JointAnimation(local_transforms=local, frames=np.arange(10, 10 + F)),
        root_transform=root, time_codes_per_second=30, meters_per_unit=0.01, up_axis="Z",
        skinning_method=method,
    )
    mesh = write_skel_asset(path, asset)
    assert mesh == "/Root/Body"
    info = stage_info(path)
    assert (info.start, info.end, info.time_codes_per_second, info.up_axis) == (10, 14, 30, "Z")
    assert info.meters_per_unit == pytest.approx(0.01)

    (c,), notes = read_characters(path)
    assert c.prim == mesh and c.kind == "skel" and c.skinning_method == method
    assert c.joint_names == ("a", "a/b") and c.joint_parents.tolist() == [-1, 0]
    np.testing.assert_array_equal(c.frames, np.arange(10, 10 + F))
    np.testing.assert_allclose(c.weights, JW, atol=1e-7)
    np.testing.assert_allclose(c.rest_points, P + [0, 2, 0], atol=1e-6)
    np.testing.assert_array_equal(c.face_vertex_indices, indices)
    np.testing.assert_allclose(c.primary_points[0], c.rest_points, atol=1e-6)  # angle 0 = bind
    # The tip bends about joint b (at x=1) by the last angle.
    tip = P[:, 0] > 1.99
    world_b = local[-1, 1] @ local[-1, 0] @ root
    expect = (P[tip] - [1.0, 0, 0]) @ world_b[:3, :3] + world_b[3, :3]
    np.testing.assert_allclose(c.primary_points[-1, tip], expect, atol=1e-5)
    # An augmented layer over a 30 fps asset keeps the input's animation on its time codes
    # (a root layer with another timeCodesPerSecond would make USD rescale the sublayer).
    out = tmp_path / "bar.secondary.usdc"
    write_augmented_layer(out, path, {mesh: c.primary_points}, c.frames)
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert layer.timeCodesPerSecond == 30 and layer.framesPerSecond == 30
    composed = Usd.Stage.Open(str(out))
    anim_attr = composed.GetPrimAtPath("/Root/Skeleton/Anim").GetAttribute("rotations")
    assert anim_attr.GetTimeSamples() == list(c.frames)
    if method == "classicLinear":
        # Independent LBS from the arrays given: sum_j w_j [p, 1] inv(bind_j) world_j(t) root.
        for f in range(F):
            world = [local[f, 0] @ root, local[f, 1] @ local[f, 0] @ root]
            Ph = np.c_[P, np.ones(n)]
            lbs = sum(JW[:, [j]] * (Ph @ np.linalg.inv(bind[j]) @ world[j]) for j in range(2))
            np.testing.assert_allclose(c.primary_points[f], lbs[:, :3], atol=1e-5)


def test_skel_asset_rigid_binding_and_component_animation(tmp_path):
    P, counts, indices = _bar(2)
    F = 3
    T = np.zeros((F, 1, 3))
    T[:, 0, 1] = [0.0, 1.0, 2.0]
    R = np.tile([1.0, 0, 0, 0], (F, 1, 1))
    path = tmp_path / "rigid.usdc"
    write_skel_asset(path, SkelAsset(
        joints=["root"], bind_transforms=np.eye(4)[None], points=P,
        face_vertex_counts=counts, face_vertex_indices=indices, joint_indices=[0],
        joint_weights=[1.0], animation=JointAnimation(translations=T, rotations=R),
    ))
    assert path.read_bytes()[:8] == b"PXR-USDC"
    (c,), _ = read_characters(path)
    assert c.weights.shape == (P.shape[0], 1) and np.all(c.weights == 1.0)
    np.testing.assert_allclose(c.primary_points, P[None] + T, atol=1e-6)


def test_write_skel_asset_rejects_bad_arrays(tmp_path):
    P, counts, indices = _bar(1)
    with pytest.raises(InputError, match="bad.usda.*joint_indices"):
        write_skel_asset(tmp_path / "bad.usda", SkelAsset(
            joints=["a"], bind_transforms=np.eye(4)[None], points=P,
            face_vertex_counts=counts, face_vertex_indices=indices,
            joint_indices=np.zeros((3, 1)), joint_weights=np.ones((3, 1)),
            animation=JointAnimation(local_transforms=np.eye(4)[None, None]),
        ))
    assert not (tmp_path / "bad.usda").exists()


def test_skel_asset_is_frozen_and_needs_an_animation(tmp_path):
    P, counts, indices = _bar(1)
    asset = SkelAsset(
        joints=["a"], bind_transforms=np.eye(4)[None], points=P, face_vertex_counts=counts,
        face_vertex_indices=indices, joint_indices=[0], joint_weights=[1.0],
        animation=JointAnimation(translations=np.zeros((2, 1, 3))),  # rotations missing
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        asset.points = P + 1
    with pytest.raises(InputError, match="none.usda.*give local_transforms, or translations"):
        write_skel_asset(tmp_path / "none.usda", asset)
    bad_frames = dataclasses.replace(
        asset, animation=JointAnimation(local_transforms=np.tile(np.eye(4), (2, 1, 1, 1)),
                                        frames=[1, 2, 3]))
    with pytest.raises(InputError, match="3 frames for 2 animation samples"):
        write_skel_asset(tmp_path / "frames.usda", bad_frames)
    assert list(tmp_path.iterdir()) == []
