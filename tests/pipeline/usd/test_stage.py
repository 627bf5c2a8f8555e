"""Tests of pipeline.usd.stage: stage metadata and errors naming the file."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.usd import StageInfo, stage_info, world_to_local
from tests.conftest import require_asset


def test_stage_info_of_assets():
    info = stage_info(require_asset("openusd/skinnedArm.usda"))
    assert isinstance(info, StageInfo)
    assert (info.start, info.end, info.time_codes_per_second) == (1.0, 10.0, 24.0)
    assert info.meters_per_unit == pytest.approx(0.01) and info.up_axis == "Y"

    bends = stage_info(require_asset("openusd/twoBends.usda"))
    assert bends.start is None and bends.end is None and bends.up_axis == "Z"

    cesium = stage_info(require_asset("usd-wg/CesiumMan/CesiumMan.usdz"))
    assert (cesium.start, cesium.end, cesium.meters_per_unit) == (1.0, 48.0, 1.0)


def test_stage_info_missing_or_unreadable(tmp_path):
    missing = tmp_path / "nope.usda"
    with pytest.raises(InputError, match="nope.usda"):
        stage_info(missing)
    junk = tmp_path / "junk.usda"
    junk.write_text("this is not usd\n")
    with pytest.raises(InputError, match="junk.usda"):
        stage_info(junk)


def test_world_to_local_inverts_row_vector_transforms(rng):
    F, n = 3, 5
    local = rng.standard_normal((F, n, 3))
    M = np.tile(np.eye(4), (F, 1, 1))
    M[:, :3, :3] = rng.standard_normal((F, 3, 3)) + 2 * np.eye(3)
    M[:, 3, :3] = rng.standard_normal((F, 3))
    world = np.einsum("fni,fij->fnj", local, M[:, :3, :3]) + M[:, None, 3, :3]
    np.testing.assert_allclose(world_to_local(world, M), local, atol=1e-12)
    with pytest.raises(ValueError, match=r"\(F, n, 3\) and \(F, 4, 4\)"):
        world_to_local(world, M[:2])
