"""Tests of pipeline.usd.points and pipeline.usd.rendered: composed points in a prim's
local space, and the world-space points every mesh renders."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.usd import read_characters, read_points, rendered_points
from tests.conftest import require_asset
from tests.pipeline.usd.helpers import GRID, make_point_cache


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
    src = require_asset("openusd/skinnedArm.usda")
    (c,), _ = read_characters(src)
    frames, points = rendered_points(src, frames=c.frames[:4])
    np.testing.assert_array_equal(frames, c.frames[:4])
    assert list(points) == [c.prim]
    np.testing.assert_array_equal(points[c.prim], c.primary_points[:4])


def test_rendered_points_skip_skinned_prims_that_are_not_meshes():
    src = require_asset("openusd/bakeSkinning/lbs.usda")
    chars, _ = read_characters(src)
    frames, points = rendered_points(src, frames=chars[0].frames[:4])
    for c in chars:
        np.testing.assert_array_equal(points[c.prim], c.primary_points[:4])
