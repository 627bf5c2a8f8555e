"""The augmented layer bounds its SkelRoots by what renders (pipeline.usd.bounds): with
skinning switched off UsdSkel would bound a SkelRoot by its joints alone."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom

from pipeline import usd
from tests.pipeline.inputs import DEMO_PRIM, DEMO_ROOT, write_demo

PURPOSES = [UsdGeom.Tokens.default_, UsdGeom.Tokens.render]


def _box(stage, path, t):
    r = UsdGeom.BBoxCache(t, PURPOSES, useExtentsHint=False).ComputeWorldBound(
        stage.GetPrimAtPath(path)).ComputeAlignedRange()
    return np.array(r.GetMin()), np.array(r.GetMax())


@pytest.mark.parametrize("prop", [False, True])
def test_the_skel_root_is_bounded_by_the_new_points_and_the_rest(tmp_path, prop):
    src = write_demo(tmp_path / "anim.usdc")
    if prop:  # a static mesh under the SkelRoot that no skeleton deforms
        stage = Usd.Stage.Open(str(src))
        cube = UsdGeom.Cube.Define(stage, f"{DEMO_ROOT}/Prop")
        cube.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, -3.0))
        stage.GetRootLayer().Save()
    (ch,), _ = usd.read_characters(src, prims=[DEMO_PRIM])
    world = ch.primary_points + np.array([2.0, 0.0, 0.0])  # the mesh moved well away
    out = tmp_path / "layer.usda"
    usd.write_augmented_layer(out, src, {DEMO_PRIM: usd.world_to_local(world, ch.mesh_to_world)},
                              ch.frames)
    before = Usd.Stage.Open(str(src))
    after = Usd.Stage.Open(str(out))
    for k in (0, 20, len(ch.frames) - 1):
        t = float(ch.frames[k])
        lo, hi = _box(after, DEMO_ROOT, t)
        want_lo, want_hi = world[k].min(axis=0), world[k].max(axis=0)
        if prop:
            plo, phi = _box(before, f"{DEMO_ROOT}/Prop", t)
            want_lo, want_hi = np.minimum(want_lo, plo), np.maximum(want_hi, phi)
        np.testing.assert_allclose(lo, want_lo, atol=1e-5)
        np.testing.assert_allclose(hi, want_hi, atol=1e-5)
        mlo, mhi = _box(after, DEMO_PRIM, t)
        assert np.all(lo <= mlo + 1e-6) and np.all(hi >= mhi - 1e-6)


def test_without_the_extent_usdskel_would_bound_the_root_by_its_joints(tmp_path):
    """What the authored extent fixes (so that the test above can fail): the same layer
    with the SkelRoot's extent removed is bounded far smaller than its mesh."""
    src = write_demo(tmp_path / "anim.usdc")
    (ch,), _ = usd.read_characters(src, prims=[DEMO_PRIM])
    out = tmp_path / "layer.usda"
    usd.write_augmented_layer(out, src, {DEMO_PRIM: usd.world_to_local(ch.primary_points,
                                                                       ch.mesh_to_world)},
                              ch.frames)
    stage = Usd.Stage.Open(str(out))
    attr = stage.GetPrimAtPath(DEMO_ROOT).GetAttribute("extent")
    assert attr.GetNumTimeSamples() == len(ch.frames)
    stage.GetRootLayer().GetPrimAtPath(DEMO_ROOT).RemoveProperty(
        stage.GetRootLayer().GetPropertyAtPath(f"{DEMO_ROOT}.extent"))
    lo, hi = _box(stage, DEMO_ROOT, 1.0)
    mlo, mhi = _box(stage, DEMO_PRIM, 1.0)
    assert np.prod(hi - lo) < 0.1 * np.prod(mhi - mlo)
