"""A shot's layer holds the shot: with ``frames`` on a longer stage it has time samples
for the simulated frames only, its time range is theirs, and its size is that of those
frames' points; ``outside_range: rig`` writes every frame of the stage as before."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from pipeline.cli import main
from pipeline.output.report import report_path
from tests.conftest import write_shot
from tests.pipeline.paint_inputs import BOX_PRIM, write_box

STAGE_FRAMES = 400
SHOT = (141, 261)   # 121 frames
RIG_SHOT = (141, 150)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The shot run twice on one 400-frame stage: ``outside_range`` shot and rig."""
    return {"shot": _run(tmp_path_factory.mktemp("shot")),
            "rig": _run(tmp_path_factory.mktemp("rig"), frames=RIG_SHOT, outside_range="rig")}


def _run(tmp_path, frames=SHOT, **extra):
    src = write_box(tmp_path / "box.usdc", frames=STAGE_FRAMES)
    out = tmp_path / "out.usdc"
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=out, frames=list(frames),
                      characters=[{"prim": BOX_PRIM,
                                   "sim_mesh": {"type": "voxel", "resolution": 6}}], **extra)
    assert main(["run", str(shot), "-q"]) == 0
    return src, out, json.loads(report_path(out).read_text())


def _samples(out):
    layer = Sdf.Layer.FindOrOpen(str(out))
    path = Sdf.Path(f"{BOX_PRIM}.points")
    return layer, [float(t) for t in layer.ListTimeSamplesForPath(path)]


def test_the_layer_of_a_121_frame_shot_holds_121_frames(runs):
    src, out, rep = runs["shot"]
    layer, times = _samples(out)
    assert times == [float(f) for f in range(SHOT[0], SHOT[1] + 1)]
    assert (layer.startTimeCode, layer.endTimeCode) == SHOT
    assert rep["outside_range"] == "shot" and rep["layer_frames"] == [141.0, 261.0]
    assert rep["layer_samples"] == 121
    stage = Usd.Stage.Open(str(src))
    n = len(UsdGeom.Mesh(stage.GetPrimAtPath(BOX_PRIM)).GetPointsAttr().Get(1))
    points_bytes = 121 * n * 3 * 4   # float32 points
    assert out.stat().st_size <= 1.2 * points_bytes + 8192, (out.stat().st_size, points_bytes)


def test_outside_range_rig_writes_every_frame_of_the_stage(runs):
    src, out, rep = runs["rig"]
    layer, times = _samples(out)
    assert len(times) == STAGE_FRAMES and rep["layer_samples"] == STAGE_FRAMES
    # outside the shot the output renders as the input does: the rig's own motion
    from pipeline import usd

    _, want = usd.rendered_points(src, [10.0, 300.0])
    _, got = usd.rendered_points(out, [10.0, 300.0])
    assert np.allclose(got[BOX_PRIM], want[BOX_PRIM], atol=1e-5)


def test_the_simulated_frames_are_the_same_either_way(runs):
    (_, out_a, rep), (_, out_b, _) = runs["shot"], runs["rig"]
    assert max(rep["characters"][0]["secondary_displacement"]) > 1e-4  # it does jiggle
    a, b = Usd.Stage.Open(str(out_a)), Usd.Stage.Open(str(out_b))
    for t in (141.0, 145.0, 150.0):
        pa = np.array(UsdGeom.Mesh(a.GetPrimAtPath(BOX_PRIM)).GetPointsAttr().Get(t))
        pb = np.array(UsdGeom.Mesh(b.GetPrimAtPath(BOX_PRIM)).GetPointsAttr().Get(t))
        assert np.array_equal(pa, pb)
