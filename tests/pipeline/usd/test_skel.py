"""Tests of pipeline.usd.skel: the primary motion, rest pose, weights and skinning
transforms of UsdSkel characters against UsdSkel itself (BakeSkinning, Pixar's baked
baselines) and against linear blend skinning of what is read."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

from pipeline.usd import read_characters, read_points, world_to_local
from tests.conftest import require_asset
from tests.pipeline.usd.helpers import GRID, POS_RTOL, QUAD_COUNTS, QUAD_INDICES, bake_skinning


CLASSIC_LBS_ASSETS = [
    "openusd/skinnedArm.usda",
    "openusd/test_lbs.usda",
    "openusd/twoBends.usda",  # mesh-level skel:joints subsets of the skeleton's joints
    "openusd/bakeSkinning/lbs.usda",
    "usd-wg/RiggedSimple/RiggedSimple.usdz",
    "usd-wg/RiggedFigure/RiggedFigure.usdz",
    "usd-wg/CesiumMan/CesiumMan.usdz",
]


@pytest.mark.parametrize("rel", CLASSIC_LBS_ASSETS)
def test_rest_weights_and_transforms_reproduce_usdskel(rel):
    """sum_j w_ij [rest_i, 1] S_j(t) = UsdSkel's skinned points: the rest points are the
    bind pose in world space, the dense weights follow the skeleton's joint order, and the
    skinning transforms act on world-space rest points."""
    chars, _ = read_characters(require_asset(rel))
    for c in chars:
        R = np.concatenate([c.rest_points, np.ones((c.n_points, 1))], axis=1)
        lbs = np.einsum("nj,nk,fjkl->fnl", c.weights, R, c.skinning_transforms)[..., :3]
        np.testing.assert_allclose(lbs, c.primary_points, atol=5 * POS_RTOL * c.extent_diagonal)


@pytest.mark.parametrize(
    "rel",
    ["openusd/twoBends.usda", "openusd/bakeSkinning/blendshapesWithNormals.usda",
     "usd-wg/CesiumMan/CesiumMan.usdz", "usd-wg/RiggedSimple/RiggedSimple.usdz"],
)
def test_primary_points_match_usdskel_bake_skinning(rel):
    path = require_asset(rel)
    chars, _ = read_characters(path)
    stage = bake_skinning(path)
    for c in chars:
        local = world_to_local(c.primary_points, c.mesh_to_world)
        attr = stage.GetPrimAtPath(c.prim).GetAttribute("points")
        samples = attr.GetTimeSamples() or [None]
        for i, t in enumerate(c.frames):
            if samples != [None] and t not in samples:
                continue
            baked = np.asarray(attr.Get(Usd.TimeCode.Default() if samples == [None] else t), float)
            np.testing.assert_allclose(local[i], baked, atol=POS_RTOL * c.extent_diagonal)


def test_blend_shapes_are_applied_before_skinning(tmp_path):
    """A mesh with a real blend shape and a moving joint: as UsdSkel.BakeSkinning, and as
    expected by hand (offset in the mesh's space, then the joint's translation)."""
    path = tmp_path / "blend.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(3)
    root = UsdSkel.Root.Define(stage, "/Root")
    skel = UsdSkel.Skeleton.Define(stage, "/Root/Skel")
    skel.GetJointsAttr().Set(["j"])
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray([Gf.Matrix4d(1)]))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray([Gf.Matrix4d(1)]))
    anim = UsdSkel.Animation.Define(stage, "/Root/Skel/Anim")
    anim.GetJointsAttr().Set(["j"])
    anim.GetBlendShapesAttr().Set(["up"])
    anim.GetRotationsAttr().Set(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0)]))
    anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)]))
    for t, w in [(1, 0.0), (2, 0.5), (3, 1.0)]:
        anim.GetTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(t, 0, 0)]), t)
        anim.GetBlendShapeWeightsAttr().Set(Vt.FloatArray([w]), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/Root/M")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(GRID.astype(np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(QUAD_COUNTS)
    mesh.GetFaceVertexIndicesAttr().Set(QUAD_INDICES)
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(False, 1).Set([0] * 6)
    binding.CreateJointWeightsPrimvar(False, 1).Set([1.0] * 6)
    binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1))
    shape = UsdSkel.BlendShape.Define(stage, "/Root/M/up")
    shape.GetOffsetsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, 1)]))
    shape.GetPointIndicesAttr().Set(Vt.IntArray([4]))
    binding.CreateBlendShapesAttr().Set(["up"])
    binding.CreateBlendShapeTargetsRel().SetTargets([shape.GetPath()])
    stage.GetRootLayer().Save()
    del stage

    (c,), notes = read_characters(path)
    assert c.has_blend_shapes
    expect = np.stack([GRID + [t, 0, 0] for t in (1, 2, 3)])
    expect[:, 4, 2] += [0.0, 0.5, 1.0]
    np.testing.assert_allclose(c.primary_points, expect, atol=1e-6)
    np.testing.assert_allclose(c.rest_points, GRID, atol=1e-6)  # the bind pose, no blend shape
    baked_stage = bake_skinning(path)
    baked = baked_stage.GetPrimAtPath("/Root/M").GetAttribute("points")
    for i, t in enumerate(c.frames):
        np.testing.assert_allclose(c.primary_points[i], np.asarray(baked.Get(t)), atol=1e-6)


@pytest.mark.parametrize("name", ["lbs", "dqs"])
def test_primary_points_match_pixar_baseline(name):
    src = require_asset(f"openusd/bakeSkinning/{name}.usda")
    base = require_asset(f"openusd/bakeSkinning/baseline/{name}.baked.usda")
    chars, _ = read_characters(src)
    for c in chars:
        ref = read_points(base, c.prim, c.frames)
        local = world_to_local(c.primary_points, c.mesh_to_world)
        np.testing.assert_allclose(local, ref, atol=1e-6)
