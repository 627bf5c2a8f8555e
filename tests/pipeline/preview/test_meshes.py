"""`pipeline.usd.meshes`: what a preview reads from a cache, as it renders."""

from __future__ import annotations

import numpy as np
import pytest

from tests.pipeline.preview.conftest import require_preview_extra

require_preview_extra()

from pipeline import usd  # noqa: E402
from pipeline.demo.shot import build_demo_cache  # noqa: E402
from pipeline.errors import InputError  # noqa: E402
from pipeline.usd.meshes import open_mesh_cache, read_mesh_points  # noqa: E402
from tests.pipeline.preview.helpers import sphere, write_cache  # noqa: E402
from tests.pipeline.usd.helpers import POS_RTOL, bake_skinning, baked_world_points  # noqa: E402

USDA = """#usda 1.0
(
    upAxis = "Z"
    metersPerUnit = 0.01
    startTimeCode = 1
    endTimeCode = 2
)
def Xform "Root"
{
    double3 xformOp:translate = (10, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    def Mesh "Shown"
    {
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points.timeSamples = {1: [(0,0,0), (1,0,0), (1,1,0), (0,1,0)],
                                        2: [(0,0,1), (1,0,1), (1,1,1), (0,1,1)]}
    }
    def Mesh "Hidden"
    {
        token visibility = "invisible"
        int[] faceVertexCounts = [3]
        int[] faceVertexIndices = [0, 1, 2]
        point3f[] points = [(0,0,0), (1,0,0), (1,1,0)]
    }
    def Mesh "Guide"
    {
        uniform token purpose = "guide"
        int[] faceVertexCounts = [3]
        int[] faceVertexIndices = [0, 1, 2]
        point3f[] points = [(0,0,0), (1,0,0), (1,1,0)]
    }
}
"""


def test_plain_stage_units_visibility_and_transforms(tmp_path):
    path = tmp_path / "s.usda"
    path.write_text(USDA)
    c = open_mesh_cache(path)
    assert c.prims == ("/Root/Shown",)
    assert any("Hidden" in n and "invisible" in n for n in c.notes)
    assert any("Guide" in n and "guide" in n for n in c.notes)
    assert (c.up_axis, c.meters_per_unit) == ("Z", 0.01)
    assert list(c.frames) == [1.0, 2.0] and c.input_path is None
    assert c.faces[0].tolist() == [[0, 1, 2], [0, 2, 3]]
    P = read_mesh_points(c)["/Root/Shown"]
    assert P.shape == (2, 4, 3)
    np.testing.assert_allclose(P[1, 2], [11, 1, 1])  # world space: the Xform applies


def test_usdskel_character_is_skinned_as_usdskel_does(tmp_path):
    path = tmp_path / "demo.usdc"
    prim = build_demo_cache(path)
    c = open_mesh_cache(path, frames=[1.0, 18.0, 30.0])
    assert c.prims == (prim,) and c.skinned == (True,)
    chars, _ = usd.read_characters(path, prims=[prim], frames=[1.0, 18.0, 30.0])
    P = read_mesh_points(c)[prim]
    # against UsdSkel.BakeSkinning of the file, through pxr's own transforms
    expect = baked_world_points(bake_skinning(path), prim, [1.0, 18.0, 30.0])
    np.testing.assert_allclose(P, expect, atol=POS_RTOL * chars[0].extent_diagonal)
    assert np.abs(P[1] - P[0]).max() > 0.1  # it moves: the skeleton's animation applies
    np.testing.assert_array_equal(c.faces[0], chars[0].faces)


def test_augmented_layer_composes_over_its_skinned_input(tmp_path):
    path = tmp_path / "demo.usdc"
    prim = build_demo_cache(path)
    frames = np.array([1.0, 18.0])
    ch = usd.read_characters(path, prims=[prim], frames=frames)[0][0]
    world = ch.primary_points + np.array([0.0, 0.05, 0.0])
    layer = tmp_path / "sub" / "layer.usda"
    layer.parent.mkdir()
    usd.write_augmented_layer(layer, path, {prim: usd.world_to_local(world, ch.mesh_to_world)},
                              frames, custom_data={"secondary:input": "../demo.usdc"})
    c = open_mesh_cache(layer)
    assert c.skinned == (False,)  # the layer switched skinning off
    assert c.input_path is not None and c.input_path.endswith("sub/../demo.usdc")
    assert open_mesh_cache(c.input_path).skinned == (True,)
    P = read_mesh_points(c, frames)[prim]
    np.testing.assert_allclose(P, world, atol=1e-5)  # float32 in the file


def test_unreadable_files_name_themselves(tmp_path):
    with pytest.raises(InputError, match="missing.usd: file not found"):
        open_mesh_cache(tmp_path / "missing.usd")
    bad = tmp_path / "bad.usda"
    bad.write_text("not usd at all")
    with pytest.raises(InputError, match="bad.usda: cannot be read as USD"):
        open_mesh_cache(bad)
    empty = tmp_path / "empty.usda"
    empty.write_text("#usda 1.0\n")
    with pytest.raises(InputError, match="no mesh renders"):
        open_mesh_cache(empty)
    X, F = sphere(1)
    c = open_mesh_cache(write_cache(tmp_path / "c.usdc", X, F))
    with pytest.raises(InputError, match="/Nope: not a mesh this cache renders"):
        read_mesh_points(c, prims=["/Nope"])
