"""Reference scenes: file names that are not prim names, ``enabled: false``, and the keys
they do not use (said, not silently ignored)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from pipeline.cli import main
from pipeline.config.shot import load_shot
from pipeline.reference.scene import read_reference_scene
from pipeline.output.report import report_path
from pipeline.shot.run import run_shot
from tests.conftest import sha256, write_shot
from tests.pipeline.inputs import sphere_copy


@pytest.mark.parametrize("name,prim", [("sphere.v2", "/sphere_v2"), ("01_sphere", "/_01_sphere"),
                                       ("sphere copy", "/sphere_copy")])
def test_a_scene_whose_file_name_is_not_a_prim_name_runs(tmp_path, capsys, name, prim):
    scene = sphere_copy(tmp_path / "scene", name)
    digest = sha256(scene)
    out = tmp_path / "out" / f"{name}.usda"
    shot = write_shot(tmp_path / "shot.yaml", input=scene, output=out, frames=[0, 1])
    assert main(["check", str(shot)]) == 0
    assert prim in capsys.readouterr().out
    assert main(["run", str(shot), "-q"]) == 0, capsys.readouterr().err
    stage = Usd.Stage.Open(str(out))
    assert stage.GetPrimAtPath(f"{prim}/render").IsA(UsdGeom.Mesh)
    assert json.loads(report_path(out).read_text())["characters"][0]["prim"] == prim
    assert sha256(scene) == digest


def test_enabled_false_writes_the_rig_only_cache_and_an_idle_report(tmp_path):
    scene = sphere_copy(tmp_path / "scene", "sphere")
    shot = load_shot(write_shot(tmp_path / "shot.yaml", input=scene,
                                output=tmp_path / "off.usdc", frames=[0, 3],
                                defaults={"enabled": False}))
    rep = run_shot(shot)
    (c,) = rep["characters"]
    assert c["enabled"] is False
    assert c["newton_iterations"] == [0, 0, 0, 0] and c["secondary_displacement"] == [0.0] * 4
    # the cache is the rig's motion of the render surface: the embedded rig positions
    sc = read_reference_scene(scene)
    from pipeline.simmesh import embed

    E = embed(sc.X, sc.T, sc.render_vertices).matrix
    stage = Usd.Stage.Open(str(shot.output))
    pts = UsdGeom.Mesh(stage.GetPrimAtPath("/sphere/render")).GetPointsAttr()
    for f in range(4):
        want = sc.to_original_units(E @ sc.rig_positions(f))
        np.testing.assert_allclose(np.asarray(pts.Get(float(f))), want, rtol=0,
                                   atol=1e-6 * np.ptp(want))
    # and it differs from a simulated run (the scene's motion is not all rig)
    on = run_shot(load_shot(write_shot(tmp_path / "on.yaml", input=scene,
                                       output=tmp_path / "on.usdc", frames=[0, 3])))
    assert max(on["characters"][0]["secondary_displacement"]) > 1e-3


def test_keys_a_reference_scene_does_not_use_are_warnings_that_name_them(tmp_path, capsys):
    scene = sphere_copy(tmp_path / "scene", "sphere")
    shot = write_shot(tmp_path / "shot.yaml", input=scene, output=tmp_path / "o.usdc",
                      frames=[0, 1], flatten=True,
                      defaults={"sim_mesh": {"resolution": 4}, "rig": "handles"},
                      characters=[{"handles": [{"position": [0, 0, 0]}], "prim": "/x"},
                                  {"prim": "/y"}])
    keys = ["flatten", "characters[1:] (1 entry)", "defaults.sim_mesh", "defaults.rig",
            "characters[0].handles", "characters[0].prim"]
    assert main(["check", str(shot)]) == 0
    out = capsys.readouterr().out
    for k in keys:
        assert k in out, (k, out)
    rep = run_shot(load_shot(shot))
    warnings = " | ".join(rep["characters"][0]["warnings"])
    for k in keys:
        assert k in warnings, (k, warnings)
    # a config without them says nothing
    plain = run_shot(load_shot(write_shot(tmp_path / "plain.yaml", input=scene,
                                          output=tmp_path / "p.usdc", frames=[0, 1])))
    assert not any("not used" in w for w in plain["characters"][0]["warnings"])
