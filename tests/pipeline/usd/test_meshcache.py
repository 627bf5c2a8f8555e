"""Tests of pipeline.usd.meshcache: standalone point caches (no input stage)."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf

from pipeline.errors import InputError
from pipeline.usd import read_characters, read_points, stage_info, write_mesh_cache
from tests.pipeline.usd.helpers import GRID, QUAD_COUNTS, QUAD_INDICES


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
