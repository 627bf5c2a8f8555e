"""Tests of pipeline.usd.characters: reading the UsdSkel characters of the assets and
point caches made in tmp_path, and bad input named by file and prim.

Third-party assets are read from ../shared/assets through `require_asset` (the tests that
need them skip, saying which file is missing, where they are absent)."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

from pipeline.errors import InputError
from pipeline.usd import Character, read_characters, read_points
from tests.conftest import require_asset
from tests.pipeline.usd.helpers import GRID, by_prim, make_point_cache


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
    chars, notes = read_characters(require_asset(rel))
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
    chars, notes = read_characters(require_asset(rel))
    assert "/Root/Curves" not in by_prim(chars)
    for prim, kind in [("/Root/Curves", "BasisCurves"), ("/Root/Sphere", "Sphere"),
                       ("/Root/Cube", "Cube"), ("/Root/Cylinder", "Cylinder")]:
        assert f"skipped {prim}: {kind} is not a mesh" in notes


def test_cesium_man_counts_and_units():
    chars, notes = read_characters(require_asset("usd-wg/CesiumMan/CesiumMan.usdz"))
    (c,) = chars
    assert (c.n_points, len(c.joint_names), c.n_frames) == (3273, 19, 48)
    assert c.meters_per_unit == 1.0
    # Y-up in world space although the asset sits under a "Z_UP" xform: about 1.5 m tall
    # in its bind (T) pose and while walking, the height UsdSkel.BakeSkinning gives too.
    assert 1.4 < np.ptp(c.rest_points[:, 1]) < 1.6
    assert np.ptp(c.rest_points[:, 1]) > 4 * np.ptp(c.rest_points[:, 2])
    assert np.all((1.4 < np.ptp(c.primary_points[:, :, 1], axis=1)) & (np.ptp(c.primary_points[:, :, 1], axis=1) < 1.6))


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
    src = require_asset("openusd/skinnedArm.usda")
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
