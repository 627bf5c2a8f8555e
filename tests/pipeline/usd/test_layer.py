"""Tests of pipeline.usd.layer (and the atomic export of pipeline.usd.output): the
augmented layer composes over the input, switches UsdSkel's skinning off for the meshes
it overrides, and leaves nothing behind on errors."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdSkel

from pipeline.errors import InputError
from pipeline.usd import (read_characters, read_points, stage_info, world_to_local,
                          write_augmented_layer)
from tests.conftest import require_asset, sha256
from tests.pipeline.usd.helpers import bake_skinning, by_prim, make_point_cache, skinned_targets


@pytest.mark.parametrize("name", ["lbs", "dqs"])
def test_writing_the_primary_motion_back_reproduces_the_baseline(tmp_path, name):
    src = require_asset(f"openusd/bakeSkinning/{name}.usda")
    base = require_asset(f"openusd/bakeSkinning/baseline/{name}.baked.usda")
    chars, _ = read_characters(src)
    overrides = {c.prim: world_to_local(c.primary_points, c.mesh_to_world) for c in chars}
    out = tmp_path / f"{name}.secondary.usdc"
    write_augmented_layer(out, src, overrides, chars[0].frames)
    for c in chars:
        got = read_points(out, c.prim, c.frames)
        ref = read_points(base, c.prim, c.frames)
        # Both are UsdSkel's float32 skinned points; the baseline is matched to float precision.
        np.testing.assert_allclose(got, ref, atol=1e-6, rtol=0)


def test_written_layer_composes_over_the_input_and_switches_skinning_off(tmp_path):
    src = require_asset("openusd/bakeSkinning/lbs.usda")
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
    targets = skinned_targets(stage)
    assert c.prim not in targets
    assert {"/Root/Mesh", "/Root/MeshWithFaceVaryingNormals", "/Root/Curves"} <= targets
    assert not UsdSkel.BindingAPI(stage.GetPrimAtPath(c.prim)).GetInheritedSkeleton()
    assert c.prim in skinned_targets(Usd.Stage.Open(str(src)))
    # Its authored (rest) normals are blocked, so renderers recompute them from our points.
    assert stage.GetPrimAtPath(c.prim).GetAttribute("normals").Get(c.frames[3]) is None
    # So read_characters no longer sees it as a skinned mesh.
    assert c.prim not in by_prim(read_characters(out)[0])
    # And UsdSkel's own baking leaves it alone while it bakes the others.
    baked = bake_skinning(out)
    battr = baked.GetPrimAtPath(c.prim).GetAttribute("points")
    for i, t in enumerate(c.frames):
        np.testing.assert_allclose(np.asarray(battr.Get(t)), local[i].astype(np.float32), rtol=0, atol=0)
    assert baked.GetPrimAtPath("/Root/Mesh").GetAttribute("points").GetNumTimeSamples() == 30


def test_default_format_is_crate_and_flatten_is_standalone(tmp_path):
    src = require_asset("openusd/skinnedArm.usda")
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
    assert c.prim not in skinned_targets(Usd.Stage.Open(str(flat)))
    info = stage_info(flat)
    assert (info.start, info.end, info.meters_per_unit) == (1.0, 10.0, pytest.approx(0.01))


def test_write_errors_leave_nothing_behind(tmp_path, monkeypatch):
    src = require_asset("openusd/skinnedArm.usda")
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

    monkeypatch.setattr("pipeline.usd.output.os.replace", boom)
    with pytest.raises(InputError, match="out.usdc: cannot write the output.*disk full"):
        write_augmented_layer(out, src, {c.prim: local}, c.frames)
    assert list(tmp_path.iterdir()) == []


def test_rewriting_an_output_replaces_it(tmp_path):
    src = require_asset("openusd/skinnedArm.usda")
    c = read_characters(src)[0][0]
    local = world_to_local(c.primary_points, c.mesh_to_world)
    out = tmp_path / "arm.usdc"
    write_augmented_layer(out, src, {c.prim: local}, c.frames)
    np.testing.assert_allclose(read_points(out, c.prim, c.frames), local, atol=1e-6)
    write_augmented_layer(out, src, {c.prim: local + 1.0}, c.frames)
    np.testing.assert_allclose(read_points(out, c.prim, c.frames), local + 1.0, atol=1e-5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.usdc"]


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
