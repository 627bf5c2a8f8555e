"""Tests of pipeline.usd_io: reading UsdSkel characters and point caches, writing layers.

Third-party assets are read from ../shared/assets (or $SECONDARY_ASSETS) and the tests
that need them skip, saying which file is missing, where they are absent.  Small stages
for bad-input cases are made with pxr in tmp_path.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from pipeline.errors import InputError
from tests.conftest import sha256
from pipeline.usd_io import (
    Character,
    StageInfo,
    read_characters,
    read_points,
    read_tet_mesh_prim,
    stage_info,
    world_to_local,
    write_augmented_layer,
    write_mesh_cache,
    write_skel_asset,
)

ASSETS = Path(
    os.environ.get("SECONDARY_ASSETS")
    or Path(__file__).resolve().parents[2].parent / "shared" / "assets"
)

#: Relative tolerance on positions, against the character's size (float32 data).
POS_RTOL = 2e-6


def asset(rel: str) -> Path:
    p = ASSETS / rel
    if not p.exists():
        pytest.skip(f"test asset {p} is absent (set SECONDARY_ASSETS to the assets folder)")
    return p




def by_prim(chars):
    return {c.prim: c for c in chars}


# ------------------------------------------------------------------------------------------
# Stage info
# ------------------------------------------------------------------------------------------


def test_stage_info_of_assets():
    info = stage_info(asset("openusd/skinnedArm.usda"))
    assert isinstance(info, StageInfo)
    assert (info.start, info.end, info.time_codes_per_second) == (1.0, 10.0, 24.0)
    assert info.meters_per_unit == pytest.approx(0.01) and info.up_axis == "Y"

    bends = stage_info(asset("openusd/twoBends.usda"))
    assert bends.start is None and bends.end is None and bends.up_axis == "Z"

    cesium = stage_info(asset("usd-wg/CesiumMan/CesiumMan.usdz"))
    assert (cesium.start, cesium.end, cesium.meters_per_unit) == (1.0, 48.0, 1.0)


def test_stage_info_missing_or_unreadable(tmp_path):
    missing = tmp_path / "nope.usda"
    with pytest.raises(InputError, match="nope.usda"):
        stage_info(missing)
    junk = tmp_path / "junk.usda"
    junk.write_text("this is not usd\n")
    with pytest.raises(InputError, match="junk.usda"):
        stage_info(junk)


# ------------------------------------------------------------------------------------------
# Reading the assets
# ------------------------------------------------------------------------------------------

# file -> (frames, {prim suffix: (points, joints)}, frames where the pose is the bind pose)
ASSET_EXPECT = {
    "openusd/skinnedArm.usda": (10, {"/Model/Arm": (12, 3)}, [1.0]),
    "openusd/test_lbs.usda": (120, {"/Root/Mesh": (86, 3)}, []),
    "openusd/twoBends.usda": (1, {"/Root/pCylinder1": (422, 4), "/Root/pCylinder2": (422, 4)}, []),
    "openusd/bakeSkinning/lbs.usda": (
        30,
        {"/Root/Mesh": (40, 3), "/Root/MeshWithFaceVaryingNormals": (12, 3), "/Root/MeshWithNormals": (12, 3)},
        [],
    ),
    "openusd/bakeSkinning/dqs.usda": (
        30,
        {"/Root/Mesh": (40, 3), "/Root/MeshWithFaceVaryingNormals": (12, 3), "/Root/MeshWithNormals": (12, 3)},
        [],
    ),
    "openusd/bakeSkinning/blendshapesWithNormals.usda": (17, {"/TestPlane/Mesh": (100, 0)}, [1.0]),
    "usd-wg/RiggedSimple/RiggedSimple.usdz": (50, {"Cylinder_2": (160, 2)}, []),
    "usd-wg/RiggedFigure/RiggedFigure.usdz": (31, {"Proxy_1": (370, 19)}, [30.0]),
    "usd-wg/CesiumMan/CesiumMan.usdz": (48, {"Cesium_Man_2": (3273, 19)}, []),
}


@pytest.mark.parametrize("rel", sorted(ASSET_EXPECT))
def test_read_asset(rel):
    n_frames, meshes, bind_frames = ASSET_EXPECT[rel]
    chars, notes = read_characters(asset(rel))
    assert len(chars) == len(meshes)
    for c in chars:
        assert isinstance(c, Character) and c.kind == "skel"
        key = next(k for k in meshes if c.prim.endswith(k))
        n, m = meshes[key]
        F = n_frames
        assert c.frames.shape == (F,)
        assert c.rest_points.shape == (n, 3) and c.primary_points.shape == (F, n, 3)
        assert c.mesh_to_world.shape == (F, 4, 4)
        assert c.weights.shape == (n, m) and len(c.joint_names) == m
        assert c.rest_points.dtype == np.float64 and c.primary_points.dtype == np.float64
        assert np.isfinite(c.primary_points).all() and np.isfinite(c.rest_points).all()
        assert c.faces.ndim == 2 and c.faces.shape[1] == 3
        assert c.faces.min() >= 0 and c.faces.max() < n
        assert c.face_vertex_counts.sum() == c.face_vertex_indices.size
        assert c.faces.shape[0] == int((c.face_vertex_counts - 2).sum())
        assert c.extent_diagonal > 0
        if m:
            np.testing.assert_allclose(c.weights.sum(axis=1), 1.0, atol=1e-5)
            assert c.skinning_transforms.shape == (F, m, 4, 4)
            assert c.joint_parents.shape == (m,) and c.joint_parents[0] == -1
        # The primary motion moves, except for twoBends' one frame and the blend shapes
        # of blendshapesWithNormals, which carry normal offsets only.
        if F > 1 and "blendshapes" not in rel:
            assert np.abs(c.primary_points - c.rest_points).max() > 1e-3 * c.extent_diagonal
        for f in bind_frames:  # the animation's keys there are the bind pose, to float precision
            i = int(np.nonzero(c.frames == f)[0][0])
            np.testing.assert_allclose(
                c.primary_points[i], c.rest_points, atol=1e-5 * c.extent_diagonal
            )
    if "blendshapes" in rel:
        assert chars[0].has_blend_shapes and chars[0].skinning_transforms is None
        assert any("blend shapes only" in s for s in notes)
        assert any("move no points" in s for s in notes)
    if rel.endswith("dqs.usda"):
        assert {c.skinning_method for c in chars} == {"dualQuaternion"}
    else:
        assert {c.skinning_method for c in chars} == {"classicLinear"}


@pytest.mark.parametrize("rel", ["openusd/bakeSkinning/lbs.usda", "openusd/bakeSkinning/dqs.usda"])
def test_non_mesh_prims_bound_to_the_skeleton_are_skipped_with_notes(rel):
    chars, notes = read_characters(asset(rel))
    assert "/Root/Curves" not in by_prim(chars)
    for prim, kind in [("/Root/Curves", "BasisCurves"), ("/Root/Sphere", "Sphere"),
                       ("/Root/Cube", "Cube"), ("/Root/Cylinder", "Cylinder")]:
        assert f"skipped {prim}: {kind} is not a mesh" in notes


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
    chars, _ = read_characters(asset(rel))
    for c in chars:
        R = np.concatenate([c.rest_points, np.ones((c.n_points, 1))], axis=1)
        lbs = np.einsum("nj,nk,fjkl->fnl", c.weights, R, c.skinning_transforms)[..., :3]
        np.testing.assert_allclose(lbs, c.primary_points, atol=5 * POS_RTOL * c.extent_diagonal)


def test_cesium_man_counts_and_units():
    chars, notes = read_characters(asset("usd-wg/CesiumMan/CesiumMan.usdz"))
    (c,) = chars
    assert (c.n_points, len(c.joint_names), c.n_frames) == (3273, 19, 48)
    assert c.meters_per_unit == 1.0
    # Y-up in world space although the asset sits under a "Z_UP" xform: about 1.5 m tall
    # in its bind (T) pose and while walking, the height UsdSkel.BakeSkinning gives too.
    assert 1.4 < np.ptp(c.rest_points[:, 1]) < 1.6
    assert np.ptp(c.rest_points[:, 1]) > 4 * np.ptp(c.rest_points[:, 2])
    assert np.all((1.4 < np.ptp(c.primary_points[:, :, 1], axis=1)) & (np.ptp(c.primary_points[:, :, 1], axis=1) < 1.6))


def _baked(path: Path):
    """UsdSkel.BakeSkinning of `path` into an in-memory layer over it."""
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.subLayerPaths.append(str(path))
    stage = Usd.Stage.Open(layer)
    assert UsdSkel.BakeSkinning(stage.Traverse())
    return stage


@pytest.mark.parametrize(
    "rel",
    ["openusd/twoBends.usda", "openusd/bakeSkinning/blendshapesWithNormals.usda",
     "usd-wg/CesiumMan/CesiumMan.usdz", "usd-wg/RiggedSimple/RiggedSimple.usdz"],
)
def test_primary_points_match_usdskel_bake_skinning(rel):
    path = asset(rel)
    chars, _ = read_characters(path)
    stage = _baked(path)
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
    baked_stage = _baked(path)
    baked = baked_stage.GetPrimAtPath("/Root/M").GetAttribute("points")
    for i, t in enumerate(c.frames):
        np.testing.assert_allclose(c.primary_points[i], np.asarray(baked.Get(t)), atol=1e-6)


@pytest.mark.parametrize("name", ["lbs", "dqs"])
def test_primary_points_match_pixar_baseline(name):
    src = asset(f"openusd/bakeSkinning/{name}.usda")
    base = asset(f"openusd/bakeSkinning/baseline/{name}.baked.usda")
    chars, _ = read_characters(src)
    for c in chars:
        ref = read_points(base, c.prim, c.frames)
        local = world_to_local(c.primary_points, c.mesh_to_world)
        np.testing.assert_allclose(local, ref, atol=1e-6)


# ------------------------------------------------------------------------------------------
# Writing a layer back
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["lbs", "dqs"])
def test_writing_the_primary_motion_back_reproduces_the_baseline(tmp_path, name):
    src = asset(f"openusd/bakeSkinning/{name}.usda")
    base = asset(f"openusd/bakeSkinning/baseline/{name}.baked.usda")
    chars, _ = read_characters(src)
    overrides = {c.prim: world_to_local(c.primary_points, c.mesh_to_world) for c in chars}
    out = tmp_path / f"{name}.secondary.usdc"
    write_augmented_layer(out, src, overrides, chars[0].frames)
    for c in chars:
        got = read_points(out, c.prim, c.frames)
        ref = read_points(base, c.prim, c.frames)
        # Both are UsdSkel's float32 skinned points; the baseline is matched to float precision.
        np.testing.assert_allclose(got, ref, atol=1e-6, rtol=0)


def _skinned_targets(stage):
    cache = UsdSkel.Cache()
    out = set()
    for prim in stage.Traverse():
        if prim.IsA(UsdSkel.Root):
            root = UsdSkel.Root(prim)
            cache.Populate(root, Usd.PrimDefaultPredicate)
            for b in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
                out |= {str(q.GetPrim().GetPath()) for q in b.GetSkinningTargets()}
    return out


def test_written_layer_composes_over_the_input_and_switches_skinning_off(tmp_path):
    src = asset("openusd/bakeSkinning/lbs.usda")
    digest = sha256(src)
    chars, _ = read_characters(src)
    c = by_prim(chars)["/Root/MeshWithNormals"]
    rng = np.random.default_rng(1)
    local = world_to_local(c.primary_points, c.mesh_to_world)
    local = local + 0.01 * rng.standard_normal(local.shape)
    out = tmp_path / "shots" / "sh010.usda"
    custom = {"tool": "secondary 0.1.0", "config_hash": "abc123", "input": str(src)}
    write_augmented_layer(out, src, {c.prim: local}, c.frames, custom_data=custom)

    assert sha256(src) == digest, "the input file was modified"
    assert out.read_bytes().startswith(b"#usda")

    layer = Sdf.Layer.FindOrOpen(str(out))
    assert layer is not None
    # Sublayers the input (by an absolute path here: tmp_path and the assets share only "/").
    (sub,) = list(layer.subLayerPaths)
    assert (out.parent / sub).resolve() == src.resolve()
    # Only 'over' specs.
    specs = []
    layer.Traverse(layer.pseudoRoot.path, lambda p: specs.append(p) if p.IsPrimPath() else None)
    assert specs and all(layer.GetPrimAtPath(p).specifier == Sdf.SpecifierOver for p in specs)
    # A points and an extent sample at every frame.
    pts_path = Sdf.Path(c.prim).AppendProperty("points")
    assert layer.ListTimeSamplesForPath(pts_path) == list(c.frames)
    assert layer.ListTimeSamplesForPath(Sdf.Path(c.prim).AppendProperty("extent")) == list(c.frames)
    # Metadata copied, custom data stored.
    assert (layer.startTimeCode, layer.endTimeCode, layer.timeCodesPerSecond) == (1, 30, 24)
    assert layer.pseudoRoot.GetInfo("upAxis") == "Y"
    assert layer.customLayerData["config_hash"] == "abc123"
    assert layer.customLayerData["tool"] == "secondary 0.1.0"

    stage = Usd.Stage.Open(str(out))
    # The composed points at each time are ours.
    attr = stage.GetPrimAtPath(c.prim).GetAttribute("points")
    for i, t in enumerate(c.frames):
        np.testing.assert_allclose(np.asarray(attr.Get(t)), local[i].astype(np.float32), rtol=0, atol=0)
    np.testing.assert_allclose(read_points(out, c.prim, c.frames), local, atol=1e-6)
    extent = np.asarray(stage.GetPrimAtPath(c.prim).GetAttribute("extent").Get(c.frames[5]))
    np.testing.assert_allclose(extent, [local[5].min(0), local[5].max(0)], atol=1e-6)
    # Skinning is off for the overridden mesh only: no skeleton binding lists it.
    targets = _skinned_targets(stage)
    assert c.prim not in targets
    assert {"/Root/Mesh", "/Root/MeshWithFaceVaryingNormals", "/Root/Curves"} <= targets
    assert not UsdSkel.BindingAPI(stage.GetPrimAtPath(c.prim)).GetInheritedSkeleton()
    assert c.prim in _skinned_targets(Usd.Stage.Open(str(src)))
    # Its authored (rest) normals are blocked, so renderers recompute them from our points.
    assert stage.GetPrimAtPath(c.prim).GetAttribute("normals").Get(c.frames[3]) is None
    # So read_characters no longer sees it as a skinned mesh.
    assert c.prim not in by_prim(read_characters(out)[0])
    # And UsdSkel's own baking leaves it alone while it bakes the others.
    baked = _baked(out)
    battr = baked.GetPrimAtPath(c.prim).GetAttribute("points")
    for i, t in enumerate(c.frames):
        np.testing.assert_allclose(np.asarray(battr.Get(t)), local[i].astype(np.float32), rtol=0, atol=0)
    assert baked.GetPrimAtPath("/Root/Mesh").GetAttribute("points").GetNumTimeSamples() == 30


def test_default_format_is_crate_and_flatten_is_standalone(tmp_path):
    src = asset("openusd/skinnedArm.usda")
    chars, _ = read_characters(src)
    c = chars[0]
    local = world_to_local(c.primary_points, c.mesh_to_world)
    for ext in (".usdc", ".usd"):
        out = tmp_path / f"arm{ext}"
        write_augmented_layer(out, src, {c.prim: local}, c.frames)
        assert out.read_bytes()[:8] == b"PXR-USDC"
    flat = tmp_path / "arm_flat.usdc"
    write_augmented_layer(flat, src, {c.prim: local}, c.frames, flatten=True, custom_data={"a": 1})
    layer = Sdf.Layer.FindOrOpen(str(flat))
    assert list(layer.subLayerPaths) == []
    assert layer.GetPrimAtPath("/Model/Skel").specifier == Sdf.SpecifierDef
    np.testing.assert_allclose(read_points(flat, c.prim, c.frames), local, atol=1e-6)
    assert c.prim not in _skinned_targets(Usd.Stage.Open(str(flat)))
    info = stage_info(flat)
    assert (info.start, info.end, info.meters_per_unit) == (1.0, 10.0, pytest.approx(0.01))


def test_write_errors_leave_nothing_behind(tmp_path, monkeypatch):
    src = asset("openusd/skinnedArm.usda")
    chars, _ = read_characters(src)
    c = chars[0]
    local = world_to_local(c.primary_points, c.mesh_to_world)
    out = tmp_path / "out.usdc"

    cases = [
        ({"/Model/Nope": local}, "/Model/Nope"),
        ({"/Model/Skel": local}, "not a Mesh"),
        ({c.prim: local[:, :5]}, "shape"),
        ({c.prim: np.where(np.arange(12)[None, :, None] == 3, np.nan, local)}, "frame 1"),
    ]
    for overrides, match in cases:
        with pytest.raises(InputError, match=match):
            write_augmented_layer(out, src, overrides, c.frames)
    with pytest.raises(InputError, match="overwrite the input"):
        write_augmented_layer(src, src, {c.prim: local}, c.frames)
    with pytest.raises(InputError, match="extension"):
        write_augmented_layer(tmp_path / "out.abc", src, {c.prim: local}, c.frames)
    with pytest.raises(InputError, match="time_codes_per_second"):
        write_augmented_layer(out, src, {c.prim: local}, c.frames, time_codes_per_second=30)
    with pytest.raises(InputError, match="distinct"):
        write_augmented_layer(out, src, {c.prim: local}, np.ones(c.n_frames))

    # A failure while writing: the temporary file is removed, out_path never appears.
    def boom(a, b):
        raise OSError("disk full")

    monkeypatch.setattr("pipeline.usd_io.os.replace", boom)
    with pytest.raises(InputError, match="out.usdc: cannot write the output.*disk full"):
        write_augmented_layer(out, src, {c.prim: local}, c.frames)
    assert list(tmp_path.iterdir()) == []


def test_rewriting_an_output_replaces_it(tmp_path):
    src = asset("openusd/skinnedArm.usda")
    c = read_characters(src)[0][0]
    local = world_to_local(c.primary_points, c.mesh_to_world)
    out = tmp_path / "arm.usdc"
    write_augmented_layer(out, src, {c.prim: local}, c.frames)
    np.testing.assert_allclose(read_points(out, c.prim, c.frames), local, atol=1e-6)
    write_augmented_layer(out, src, {c.prim: local + 1.0}, c.frames)
    np.testing.assert_allclose(read_points(out, c.prim, c.frames), local + 1.0, atol=1e-5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.usdc"]


# ------------------------------------------------------------------------------------------
# Point caches and bad input made in tmp_path
# ------------------------------------------------------------------------------------------

QUAD_COUNTS = [4, 4]
QUAD_INDICES = [0, 1, 4, 3, 1, 2, 5, 4]
GRID = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], float)


def make_point_cache(path: Path, frames=(1, 2, 3), counts=None, nan_at=None, time_range=True,
                     translate=(0.0, 0.0, 0.0)):
    stage = Usd.Stage.CreateNew(str(path))
    if time_range:
        stage.SetStartTimeCode(frames[0])
        stage.SetEndTimeCode(frames[-1])
    xf = UsdGeom.Xform.Define(stage, "/World")
    xf.AddTranslateOp().Set(Gf.Vec3d(*translate))
    mesh = UsdGeom.Mesh.Define(stage, "/World/Cloth")
    mesh.GetFaceVertexCountsAttr().Set(QUAD_COUNTS)
    mesh.GetFaceVertexIndicesAttr().Set(QUAD_INDICES)
    UsdGeom.BasisCurves.Define(stage, "/World/Hair").GetPointsAttr().Set([(0, 0, 0), (0, 1, 0)])
    for i, t in enumerate(frames):
        n = GRID.shape[0] if counts is None else counts[i]
        P = np.resize(GRID, (n, 3)) + [0, 0, 0.1 * i]
        if nan_at is not None and nan_at == t:
            P[2, 1] = np.nan
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(P.astype(np.float32)), float(t))
    stage.GetRootLayer().Save()
    return path


def test_point_cache_reads_in_world_space(tmp_path):
    path = make_point_cache(tmp_path / "cache.usda", translate=(10.0, 0.0, 0.0))
    chars, notes = read_characters(path, prims=["/World/Cloth"])
    (c,) = chars
    assert c.kind == "points" and c.weights is None and c.joint_names == ()
    np.testing.assert_array_equal(c.frames, [1, 2, 3])
    expect = GRID[None] + np.array([[0, 0, 0.0], [0, 0, 0.1], [0, 0, 0.2]])[:, None] + [10, 0, 0]
    np.testing.assert_allclose(c.primary_points, expect, atol=1e-6)
    np.testing.assert_allclose(c.rest_points, expect[0], atol=1e-6)
    np.testing.assert_allclose(c.mesh_to_world[:, 3, :3], [[10, 0, 0]] * 3)
    assert c.faces.tolist() == [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]]
    # read_points gives the local (composed) points.
    np.testing.assert_allclose(read_points(path, "/World/Cloth", [2]), expect[1:2] - [10, 0, 0], atol=1e-6)
    # Explicit frames, between samples: linear interpolation by USD.
    c2 = read_characters(path, prims=["/World/Cloth"], frames=[1.5])[0][0]
    np.testing.assert_allclose(c2.primary_points[0], expect[0] + [0, 0, 0.05], atol=1e-6)


def test_layer_sublayers_the_input_by_a_relative_path(tmp_path):
    src = make_point_cache(tmp_path / "caches" / "cache.usda")
    c = read_characters(src, prims=["/World/Cloth"])[0][0]
    out = tmp_path / "shots" / "sh010" / "out.usdc"
    write_augmented_layer(out, src, {c.prim: c.primary_points}, c.frames)
    assert list(Sdf.Layer.FindOrOpen(str(out)).subLayerPaths) == ["../../caches/cache.usda"]
    np.testing.assert_allclose(read_points(out, c.prim, c.frames), c.primary_points, atol=1e-6)
    # A point cache outside any SkelRoot gets no skel:skeleton opinion.
    assert not Sdf.Layer.FindOrOpen(str(out)).GetRelationshipAtPath("/World/Cloth.skel:skeleton")
    # The folder can move as a whole.
    moved = tmp_path.parent / (tmp_path.name + "_moved")
    tmp_path.rename(moved)
    try:
        out2 = moved / "shots" / "sh010" / "out.usdc"
        np.testing.assert_allclose(read_points(out2, c.prim, c.frames), c.primary_points, atol=1e-6)
    finally:
        moved.rename(tmp_path)


def test_no_time_range_uses_the_union_of_samples(tmp_path):
    path = make_point_cache(tmp_path / "cache.usda", frames=(3, 7, 9), time_range=False)
    c = read_characters(path, prims=["/World/Cloth"])[0][0]
    np.testing.assert_array_equal(c.frames, [3, 7, 9])


def test_no_skinned_mesh_and_no_prims_is_an_error(tmp_path):
    path = make_point_cache(tmp_path / "cache.usda")
    with pytest.raises(InputError, match="cache.usda.*no skinned meshes"):
        read_characters(path)


def test_bad_input_is_named(tmp_path):
    good = make_point_cache(tmp_path / "cache.usda")
    with pytest.raises(InputError, match="missing.usda"):
        read_characters(tmp_path / "missing.usda")
    with pytest.raises(InputError, match=r"cache.usda: /World/Nope: no such prim"):
        read_characters(good, prims=["/World/Nope"])
    with pytest.raises(InputError, match=r"cache.usda: /World/Hair: is a BasisCurves, not a Mesh"):
        read_characters(good, prims=["/World/Hair"])
    with pytest.raises(InputError, match=r"cache.usda: /World: is a Xform, not a Mesh"):
        read_characters(good, prims=["/World"])
    with pytest.raises(InputError, match=r"cache.usda: /World/Nope"):
        read_points(good, "/World/Nope", [1])

    changing = make_point_cache(tmp_path / "changing.usda", counts=[6, 6, 5])
    with pytest.raises(InputError, match=r"changing.usda: /World/Cloth: point count changes"):
        read_characters(changing, prims=["/World/Cloth"])

    nan = make_point_cache(tmp_path / "nan.usda", nan_at=2)
    with pytest.raises(InputError, match=r"nan.usda: /World/Cloth: .*not finite.*frame 2"):
        read_characters(nan, prims=["/World/Cloth"])


def test_skinned_mesh_with_bad_weights_is_named(tmp_path):
    src = asset("openusd/skinnedArm.usda")
    path = tmp_path / "arm_bad_weights.usda"
    layer = Sdf.Layer.CreateNew(str(path))
    layer.subLayerPaths.append(str(src))
    layer.startTimeCode, layer.endTimeCode = 1, 10
    stage = Usd.Stage.Open(layer)
    binding = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Model/Arm"))
    binding.GetJointIndicesAttr().Set(Vt.IntArray([0] * 11))
    binding.GetJointWeightsAttr().Set(Vt.FloatArray([1.0] * 11))
    layer.Save()
    with pytest.raises(InputError, match=r"arm_bad_weights.usda: /Model/Arm: joint weights do not match the point count"):
        read_characters(path)

    nan_path = tmp_path / "arm_nan.usda"
    layer = Sdf.Layer.CreateNew(str(nan_path))
    layer.subLayerPaths.append(str(src))
    stage = Usd.Stage.Open(layer)
    pts = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/Model/Arm")).GetPointsAttr().Get(), float)
    pts[4, 0] = np.inf
    UsdGeom.Mesh(stage.GetPrimAtPath("/Model/Arm")).GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    layer.Save()
    with pytest.raises(InputError, match=r"arm_nan.usda: /Model/Arm: .*not finite"):
        read_characters(nan_path)


# ------------------------------------------------------------------------------------------
# write_skel_asset -> read_characters
# ------------------------------------------------------------------------------------------


def _translate(x, y, z):
    M = np.eye(4)
    M[3, :3] = (x, y, z)
    return M


def _rot_z(a):
    M = np.eye(4)
    c, s = np.cos(a), np.sin(a)
    M[:2, :2] = [[c, s], [-s, c]]  # row-vector convention
    return M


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
    bind = np.stack([np.eye(4), _translate(1.0, 0, 0)])  # joint world (skel-space) bind poses
    w1 = np.clip(P[:, 0] - 0.5, 0.0, 1.0)
    JI = np.tile([0, 1], (n, 1))
    JW = np.stack([1 - w1, w1], axis=1)
    F = 5
    angles = np.linspace(0.0, 0.8, F)
    local = np.stack([np.stack([np.eye(4), _rot_z(a) @ _translate(1.0, 0, 0)]) for a in angles])
    root = _translate(0.0, 2.0, 0.0)
    path = tmp_path / "bar.usda"
    mesh = write_skel_asset(
        path, joints=["a", "b"], joint_parents=[-1, 0], bind_transforms=bind, points=P,
        face_vertex_counts=counts, face_vertex_indices=indices, joint_indices=JI,
        joint_weights=JW, local_transforms=local, frames=np.arange(10, 10 + F),
        root_transform=root, time_codes_per_second=30, meters_per_unit=0.01, up_axis="Z",
        skinning_method=method,
    )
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
    write_skel_asset(
        path, joints=["root"], bind_transforms=np.eye(4)[None], points=P,
        face_vertex_counts=counts, face_vertex_indices=indices, joint_indices=[0],
        joint_weights=[1.0], translations=T, rotations=R,
    )
    assert path.read_bytes()[:8] == b"PXR-USDC"
    (c,), _ = read_characters(path)
    assert c.weights.shape == (P.shape[0], 1) and np.all(c.weights == 1.0)
    np.testing.assert_allclose(c.primary_points, P[None] + T, atol=1e-6)


def test_write_skel_asset_rejects_bad_arrays(tmp_path):
    P, counts, indices = _bar(1)
    with pytest.raises(InputError, match="bad.usda.*joint_indices"):
        write_skel_asset(
            tmp_path / "bad.usda", joints=["a"], bind_transforms=np.eye(4)[None], points=P,
            face_vertex_counts=counts, face_vertex_indices=indices,
            joint_indices=np.zeros((3, 1)), joint_weights=np.ones((3, 1)),
            local_transforms=np.eye(4)[None, None],
        )
    assert not (tmp_path / "bad.usda").exists()


# ------------------------------------------------------------------------------------------
# Tet meshes
# ------------------------------------------------------------------------------------------


def test_read_tet_mesh_prim(tmp_path):
    if not hasattr(UsdGeom, "TetMesh"):
        pytest.skip("this usd-core has no UsdGeom.TetMesh")
    path = tmp_path / "tets.usda"
    stage = Usd.Stage.CreateNew(str(path))
    xf = UsdGeom.Xform.Define(stage, "/Sim")
    xf.AddTranslateOp().Set(Gf.Vec3d(0, 0, 5))
    tm = UsdGeom.TetMesh.Define(stage, "/Sim/Tets")
    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    T = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
    tm.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(X.astype(np.float32)))
    tm.GetTetVertexIndicesAttr().Set(Vt.Vec4iArray([Gf.Vec4i(*map(int, t)) for t in T]))
    UsdGeom.Mesh.Define(stage, "/Sim/Surface")
    stage.GetRootLayer().Save()

    Xw, Tw = read_tet_mesh_prim(path, "/Sim/Tets")
    np.testing.assert_allclose(Xw, X + [0, 0, 5])
    np.testing.assert_array_equal(Tw, T)
    Xl, _ = read_tet_mesh_prim(path, "/Sim/Tets", world=False)
    np.testing.assert_allclose(Xl, X)
    with pytest.raises(InputError, match=r"tets.usda: /Sim/Nope: no such prim"):
        read_tet_mesh_prim(path, "/Sim/Nope")
    with pytest.raises(InputError, match=r"tets.usda: /Sim/Surface: .*not a TetMesh"):
        read_tet_mesh_prim(path, "/Sim/Surface")


# ------------------------------------------------------------------------------------------
# Standalone point caches (no input stage)
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_write_mesh_cache_round_trip(tmp_path, ext):
    F = 4
    P = np.stack([GRID + [0, 0, 0.25 * f] for f in range(F)])
    tris = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    out = tmp_path / f"ref{ext}"
    custom = {"secondary:input": "sphere.json", "secondary:config_sha256": "f00", "frames": [1, 4]}
    write_mesh_cache(out, "/sphere/render", P, tris, np.arange(1, F + 1),
                     time_codes_per_second=30, custom_data=custom)
    info = stage_info(out)
    assert (info.start, info.end, info.time_codes_per_second) == (1, F, 30)
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert layer.customLayerData["secondary:config_sha256"] == "f00"
    assert list(layer.customLayerData["frames"]) == [1, 4]
    assert layer.defaultPrim == "sphere"
    np.testing.assert_allclose(read_points(out, "/sphere/render", np.arange(1, F + 1)), P, atol=1e-6)
    (c,), _ = read_characters(out, prims=["/sphere/render"])
    assert c.kind == "points" and c.faces.tolist() == tris.tolist()
    # Quads given as (counts, indices) work too; bad faces are named.
    write_mesh_cache(out, "/a/b/c", P, (QUAD_COUNTS, QUAD_INDICES), np.arange(F))
    assert read_points(out, "/a/b/c", [0]).shape == (1, 6, 3)
    with pytest.raises(InputError, match="faces do not index"):
        write_mesh_cache(out, "/a", P, tris + 10, np.arange(F))
