"""Paint maps and id regions on a point cache (``rig: handles``) simulated on a tet sim
mesh: the weights transfer of the paint maps is the render-to-sim one, never the
point cache's displacement transfer (they were one variable once, and ``check``, ``run``,
``batch`` and ``augment`` crashed with an AttributeError)."""

from __future__ import annotations

import json

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from pipeline.cli import main
from pipeline.output.report import report_path
from tests.conftest import write_shot
from tests.pipeline.shot.test_shots import HANDLES, _point_cache_stage, _squash


def _painted_point_cache(tmp_path):
    cache = tmp_path / "blob.usda"
    V = _point_cache_stage(cache, _squash)
    stage = Usd.Stage.Open(str(cache))
    api = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/Blob"))
    stiff = np.where(V[:, 1] > 0, 4.0, 1.0)
    api.CreatePrimvar("secondary:stiffness", Sdf.ValueTypeNames.FloatArray,
                      UsdGeom.Tokens.vertex).Set(stiff.tolist())
    api.CreatePrimvar("part", Sdf.ValueTypeNames.IntArray,
                      UsdGeom.Tokens.vertex).Set((V[:, 1] < 0).astype(int).tolist())
    stage.GetRootLayer().Save()
    return cache


def _shot(tmp_path, cache):
    return write_shot(tmp_path / "shot.yaml", input=cache, output=tmp_path / "out.usdc",
                      characters=[{"prim": "/World/Blob", "handles": HANDLES,
                                   "sim_mesh": {"type": "voxel", "resolution": 6},
                                   "regions": [{"primvar": "part", "value": 1,
                                                "material": {"youngs_modulus": 5.0e4}}]}])


def test_a_point_cache_with_a_stiffness_map_and_an_id_region_checks_and_runs(tmp_path):
    shot = _shot(tmp_path, _painted_point_cache(tmp_path))
    assert main(["check", str(shot)]) == 0
    assert main(["run", str(shot), "-q"]) == 0
    (ch,) = json.loads(report_path(tmp_path / "out.usdc").read_text())["characters"]
    lo, hi = ch["paint"]["stiffness_map"]["element_range"]
    assert lo < 1.01 and hi > 3.99
    assert ch["paint"]["regions"][0]["elements"] > 0
    E = ch["material_effective"]["youngs_modulus"]
    assert E["min"] < 0.99e5 and E["max"] > 1.01e5   # the region and the map both act
    assert all(ch["converged"]) and max(ch["secondary_displacement"]) > 0


def test_region_ids_that_are_not_whole_numbers_exit_2(tmp_path, capsys):
    """Second probe of issue 16: a float id primvar of 0.5 was rounded to region 0
    without a word; ids must be whole numbers (a float primvar of whole ids still works)."""
    from tests.conftest import assert_refused

    cache = _painted_point_cache(tmp_path)
    stage = Usd.Stage.Open(str(cache))
    api = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/Blob"))
    n = len(stage.GetPrimAtPath("/World/Blob").GetAttribute("points").Get(1))
    api.CreatePrimvar("partf", Sdf.ValueTypeNames.FloatArray,
                      UsdGeom.Tokens.vertex).Set([0.5] * n)
    stage.GetRootLayer().Save()
    shot = _shot(tmp_path, cache)
    shot.write_text(shot.read_text().replace("part", "partf"))
    for command in (["check", shot], ["run", shot, "-q"]):
        assert_refused(capsys, command, names=[str(cache), "/World/Blob", "regions[0]",
                                               "primvars:partf", "whole"],
                       inputs=[cache], absent=[tmp_path / "out.usdc"])
