"""Tests of pipeline.usd.points and pipeline.usd.rendered: composed points in a prim's
local space, and the world-space points every mesh renders."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.usd import read_characters, read_points, rendered_points
from tests.conftest import require_asset
from tests.pipeline.usd.helpers import (GRID, POS_RTOL, bake_skinning, baked_frames,
                                        baked_world_points, make_point_cache)


def test_read_points_of_any_point_based_prim(tmp_path):
    path = make_point_cache(tmp_path / "cache.usda", translate=(10.0, 0.0, 0.0))
    local = read_points(path, "/World/Cloth", [1, 3])
    np.testing.assert_allclose(local, np.stack([GRID, GRID + [0, 0, 0.2]]), atol=1e-6)
    np.testing.assert_allclose(read_points(path, "/World/Hair", [1])[0], [[0, 0, 0], [0, 1, 0]])
    with pytest.raises(InputError, match=r"cache.usda: /World: is a Xform, not a mesh"):
        read_points(path, "/World", [1])
    with pytest.raises(InputError, match=r"cache.usda: no frames given"):
        read_points(path, "/World/Cloth", [])


def test_rendered_points_of_a_point_cache_are_in_world_space(tmp_path):
    path = make_point_cache(tmp_path / "cache.usda", translate=(10.0, 0.0, 0.0))
    frames, points = rendered_points(path)
    np.testing.assert_array_equal(frames, [1, 2, 3])
    assert list(points) == ["/World/Cloth"]  # meshes only: not the BasisCurves
    expect = GRID[None] + np.array([0.0, 0.1, 0.2])[:, None, None] * [0, 0, 1] + [10, 0, 0]
    np.testing.assert_allclose(points["/World/Cloth"], expect, atol=1e-6)


def test_rendered_points_of_skinned_meshes_are_usdskels():
    """World-space points as UsdSkel.BakeSkinning skins them (at its samples, the
    skeleton's keys: frames 1 and 10 of this asset)."""
    src = require_asset("openusd/skinnedArm.usda")
    (c,), _ = read_characters(src)
    baked = bake_skinning(src)
    keys = baked_frames(baked, c.prim)[:4]
    assert len(keys) >= 2
    frames, points = rendered_points(src, frames=keys)
    np.testing.assert_array_equal(frames, keys)
    assert list(points) == [c.prim]
    expect = baked_world_points(baked, c.prim, keys)
    assert np.abs(expect[-1] - expect[0]).max() > 0.1 * c.extent_diagonal  # the arm bends
    np.testing.assert_allclose(points[c.prim], expect, atol=POS_RTOL * c.extent_diagonal)


def test_rendered_points_skip_skinned_prims_that_are_not_meshes():
    src = require_asset("openusd/bakeSkinning/lbs.usda")
    chars, _ = read_characters(src)
    baked = bake_skinning(src)
    keys = baked_frames(baked, chars[0].prim)[:4]
    frames, points = rendered_points(src, frames=keys)
    assert set(points) == {c.prim for c in chars}  # the skinned meshes, and only those
    for c in chars:
        np.testing.assert_allclose(points[c.prim], baked_world_points(baked, c.prim, keys),
                                   atol=POS_RTOL * c.extent_diagonal)
