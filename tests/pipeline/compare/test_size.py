"""One "% of size" for ``run`` and ``compare`` (issue 16, defect 17): the run's summary
and report divide by the bounding-box diagonal of the mesh at rest, compare divided by
the first frame's posed box (1.097% against 1.177% for one cache). Compare now takes
the run's size for a skinned mesh (docs/cli.md)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.demo.character import build_demo_character
from pipeline.demo.shot import demo_asset
from pipeline.output.report import report_path
from pipeline.usd import JointAnimation, write_skel_asset
from tests.conftest import write_shot
from tests.pipeline.inputs import DEMO_PRIM


def test_run_and_compare_give_one_percentage_of_size(tmp_path, capsys):
    c = build_demo_character()
    local = np.array(c.local_transforms, dtype=float)
    local[:, 0, :3, :3] *= 1.25  # the root scaled: every pose is larger than the rest
    src = tmp_path / "anim.usdc"
    write_skel_asset(src, demo_asset(animation=JointAnimation(
        local_transforms=local, frames=list(range(c.frames[0], c.frames[1] + 1)))))
    out = tmp_path / "out.usdc"
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=out, frames=[1, 30],
                      defaults={"sim_mesh": {"type": "voxel", "resolution": 4}})
    assert main(["run", str(shot), "-q"]) == 0
    summary = capsys.readouterr().out
    ran = max(json.loads(report_path(out).read_text())["characters"][0]
              ["secondary_displacement"])
    assert ran > 1e-3
    assert f"max secondary {ran:.3%} of size" in summary
    for a, b in ((src, out), (out, src)):
        js = tmp_path / "cmp.json"
        assert main(["compare", str(a), str(b), "--json", str(js)]) == 0
        (row,) = json.loads(js.read_text())["prims"]
        assert row["prim"] == DEMO_PRIM
        assert row["relative"] == pytest.approx(ran, rel=1e-4)
        assert f"{ran:.3%}" in capsys.readouterr().out
