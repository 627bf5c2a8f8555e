"""Paint maps and regions on a skinned box (issue 11): the mask blends the secondary
motion out exactly, a painted stiffness of 100 stiffens its region by more than 10x,
regions by joint names and by primvar ids, and what is missing exits 2 naming it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.usd import read_points
from tests.conftest import assert_refused, write_shot
from tests.pipeline.paint_inputs import BOX_PRIM, LENGTH, box_points, write_box

FRAMES = list(range(1, 25))
SIZE = float(np.linalg.norm([LENGTH, 0.5, 0.5]))


def _run(tmp_path, name, primvars=None, **character):
    stage = write_box(tmp_path / f"{name}.usda", primvars)
    out = tmp_path / f"{name}_out.usdc"
    shot = write_shot(tmp_path / f"{name}.yaml", input=stage, output=out,
                      characters=[{"prim": BOX_PRIM, "sim_mesh": {"resolution": 16},
                                   **character}])
    assert main(["run", str(shot), "--quiet"]) == 0
    report = json.loads((tmp_path / f"{name}_out.usdc.report.json").read_text())
    return read_points(out, BOX_PRIM, FRAMES), report["characters"][0]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The rig alone, the unmasked and the painted runs, once for the module."""
    tmp = tmp_path_factory.mktemp("paint")
    P, _ = box_points()
    x = P[:, 0]
    half = (x >= 0).astype(float)
    ramp = np.clip((x - 0.2) / 0.6, 0.0, 1.0)
    stiff = np.where(x > 0.3, 100.0, 1.0)
    tip = (x > 0.3).astype(np.int32)
    out = {"x": x}
    out["rig"], _ = _run(tmp, "rig", enabled=False)
    out["free"], out["free_report"] = _run(tmp, "free")
    out["half"], out["half_report"] = _run(tmp, "half", {"secondary:mask": half})
    out["ramp"], _ = _run(tmp, "ramp", {"paint:blend": ramp}, mask_map="paint:blend")
    out["stiff"], out["stiff_report"] = _run(tmp, "stiff", {"secondary:stiffness": stiff})
    out["ids"], out["ids_report"] = _run(
        tmp, "ids", {"region_id": tip},
        regions=[{"primvar": "region_id", "value": 1, "material": {"youngs_modulus": 1e7}}])
    out["joints"], out["joints_report"] = _run(
        tmp, "joints", regions=[{"joints": ["tip"], "material": {"youngs_modulus": 1e7}}])
    out["tmp"] = tmp
    return out


def _motion(points, rig):
    return np.linalg.norm(points - rig, axis=2)  # (F, r) secondary motion per vertex


def test_a_mask_of_zero_leaves_the_rig_exactly_and_one_the_unmasked_motion(runs):
    rig, free, half, x = runs["rig"], runs["free"], runs["half"], runs["x"]
    moved = _motion(half, rig)
    assert moved[:, x < 0].max() < 1e-9 * SIZE
    assert _motion(free, rig)[:, x < 0].max() > 1e-3 * SIZE  # there was motion to mask
    np.testing.assert_array_equal(half[:, x >= 0], free[:, x >= 0])
    assert runs["half_report"]["paint"]["mask_map"]["zero_points"] == int(np.sum(x < 0))
    # the report measures what is written: the masked motion, not the solved one
    written = _motion(half, rig).max(axis=1) / SIZE
    np.testing.assert_allclose(runs["half_report"]["secondary_displacement"], written,
                               atol=1e-6)
    assert sum(runs["half_report"]["secondary_displacement"]) < \
        sum(runs["free_report"]["secondary_displacement"])


def test_a_mask_that_ramps_over_a_band_ramps_the_motion(runs):
    rig, free, ramp, x = runs["rig"], runs["free"], runs["ramp"], runs["x"]
    weight = np.clip((x - 0.2) / 0.6, 0.0, 1.0)
    d_free, d_ramp = free - rig, ramp - rig
    # the blend is exact up to the points' float32 rounding
    np.testing.assert_allclose(d_ramp, weight[None, :, None] * d_free, atol=2e-7 * SIZE)
    band = (x > 0.25) & (x < 0.75)
    ratio = _motion(ramp, rig)[:, band].sum(0) / _motion(free, rig)[:, band].sum(0)
    np.testing.assert_allclose(ratio, weight[band], atol=1e-4)  # the motion ramps with it
    assert len(np.unique(x[band])) >= 3 and np.ptp(ratio) > 0.3  # a ramp, not a step


def _surface_strain(points, rig, faces):
    """Per frame and triangle: |E| of the in-plane Green strain from the rig's shape to
    the written one."""
    a, b, c = (rig[:, faces[:, i]] for i in range(3))
    A, B, C = (points[:, faces[:, i]] for i in range(3))
    e1, e2 = b - a, c - a
    f1, f2 = B - A, C - A
    G0 = np.stack([np.stack([(e1 * e1).sum(-1), (e1 * e2).sum(-1)], -1),
                   np.stack([(e2 * e1).sum(-1), (e2 * e2).sum(-1)], -1)], -2)
    G1 = np.stack([np.stack([(f1 * f1).sum(-1), (f1 * f2).sum(-1)], -1),
                   np.stack([(f2 * f1).sum(-1), (f2 * f2).sum(-1)], -1)], -2)
    E = 0.5 * (np.linalg.solve(G0, G1) - np.eye(2))
    return np.linalg.norm(E, axis=(-2, -1))


def _region_strain(runs, key, inside):
    _, faces = box_points()
    tri = inside[faces].all(axis=1)
    return _surface_strain(runs[key], runs["rig"], faces)[:, tri].mean()


def test_a_stiffness_map_of_100_cuts_its_regions_own_strain_tenfold(runs):
    x = runs["x"]
    tip = x > 0.45  # well inside the painted part (its edge is averaged by the transfer)
    free, stiff = _region_strain(runs, "free", tip), _region_strain(runs, "stiff", tip)
    assert free > 1e-4
    assert stiff < free / 10, (free, stiff)
    rest = x < -0.45  # the unpainted part still jiggles
    assert _region_strain(runs, "stiff", rest) > 0.3 * _region_strain(runs, "free", rest)
    paint = runs["stiff_report"]["paint"]["stiffness_map"]
    assert paint["range"] == [1.0, 100.0]
    assert runs["stiff_report"]["material_effective"]["youngs_modulus"]["max"] > 90 * 1e5


def test_regions_by_joint_name_and_by_primvar_id_get_their_material(runs):
    x = runs["x"]
    tip = x > 0.45
    free = _region_strain(runs, "free", tip)
    for key in ("joints", "ids"):
        assert _region_strain(runs, key, tip) < free / 10, key
        region = runs[f"{key}_report"]["paint"]["regions"][0]
        assert region["elements"] > 0
        E = runs[f"{key}_report"]["material_effective"]["youngs_modulus"]
        assert E["min"] == 1e5 and E["max"] == 1e7
    assert runs["joints_report"]["paint"]["regions"][0]["joints"] == ["tip"]


def test_a_missing_primvar_or_joint_exits_2_naming_the_prim_and_it(tmp_path, capsys):
    stage = write_box(tmp_path / "box.usda")
    out = tmp_path / "out.usdc"
    for i, (extra, names) in enumerate([
            ({"mask_map": "paint:nowhere"}, ["primvars:paint:nowhere", "mask_map"]),
            ({"stiffness_map": "primvars:soft"}, ["primvars:soft", "stiffness_map"]),
            ({"regions": [{"primvar": "ids", "value": 2, "material": {"youngs_modulus": 1e6}}]},
             ["primvars:ids", "regions[0]"]),
            ({"regions": [{"joints": ["root", "elbow"], "material": {"youngs_modulus": 1e6}}]},
             ["'elbow'", "regions[0].joints", "tip"])]):
        shot = write_shot(tmp_path / f"s{i}.yaml", input=stage, output=out,
                          characters=[{"prim": BOX_PRIM, "sim_mesh": {"resolution": 6},
                                       **extra}])
        assert_refused(capsys, ["run", shot], names=[BOX_PRIM] + names, inputs=[stage],
                       absent=[out])


def test_bad_maps_exit_2(tmp_path, capsys):
    P, _ = box_points()
    out = tmp_path / "out.usdc"
    for i, (pv, names) in enumerate([({"secondary:mask": np.full(len(P), 1.5)}, ["[0, 1]"]),
                                     ({"secondary:stiffness": np.zeros(len(P))},
                                      ["positive"])]):
        stage = write_box(tmp_path / f"b{i}.usda", pv)
        shot = write_shot(tmp_path / f"b{i}.yaml", input=stage, output=out,
                          characters=[{"prim": BOX_PRIM, "sim_mesh": {"resolution": 6}}])
        assert_refused(capsys, ["run", shot], names=[BOX_PRIM] + list(pv) + names,
                       inputs=[stage], absent=[out])


def test_mask_map_false_reads_no_mask(tmp_path):
    P, _ = box_points()
    pts, rep = _run(tmp_path, "off", {"secondary:mask": np.zeros(len(P))}, mask_map=False)
    rig, _ = _run(tmp_path, "offrig", enabled=False)
    assert "paint" not in rep
    assert _motion(pts, rig).max() > 1e-3 * SIZE


def test_the_maps_of_a_stage_in_memory_reach_the_api(runs):
    from pxr import Usd, UsdGeom

    from pipeline import augment
    from pipeline.usd import skel_asset_stage
    from tests.pipeline.paint_inputs import box_asset

    x = runs["x"]
    stage = skel_asset_stage(box_asset(primvars={"secondary:mask": (x >= 0).astype(float)}))
    char = {"prim": BOX_PRIM, "sim_mesh": {"resolution": 16}}
    got = []
    for c in ({"characters": [char]}, {"characters": [char | {"enabled": False}]}):
        over = Usd.Stage.Open(stage.GetRootLayer())
        layer = augment(over, c)
        over.GetSessionLayer().subLayerPaths.insert(0, layer.identifier)
        attr = UsdGeom.Mesh(over.GetPrimAtPath(BOX_PRIM)).GetPointsAttr()
        got.append(np.array([np.asarray(attr.Get(float(t))) for t in FRAMES]))
    masked, rig = got
    np.testing.assert_array_equal(masked[:, x < 0], rig[:, x < 0])
    np.testing.assert_array_equal(masked, runs["half"])  # what `secondary run` writes


def test_region_ids_on_faces_are_taken_by_majority_not_averaged(tmp_path):
    """Ids 1 and 3 on the two halves' faces (uniform): a point on the seam takes one of
    them, never their mean 2; the id 2 region is empty and says so."""
    from pxr import Sdf, Usd, UsdGeom, Vt

    from pipeline.usd import read_point_primvars

    stage_path = write_box(tmp_path / "ids.usda")
    stage = Usd.Stage.Open(str(stage_path))
    P, F = box_points()
    face_x = P[F].mean(axis=1)[:, 0]
    pv = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(BOX_PRIM)).CreatePrimvar(
        "region_id", Sdf.ValueTypeNames.IntArray, UsdGeom.Tokens.uniform)
    pv.Set(Vt.IntArray([1 if x < 0 else 3 for x in face_x]))
    stage.GetRootLayer().Save()
    ids = read_point_primvars(stage_path, BOX_PRIM, ["region_id"], 1.0, ids={"region_id"})
    assert set(np.unique(ids["region_id"])) == {1.0, 3.0}
    averaged = read_point_primvars(stage_path, BOX_PRIM, ["region_id"], 1.0)["region_id"]
    assert np.any(averaged == 2.0)  # what a map (not an id) would get on the seam
    out = tmp_path / "ids_out.usdc"
    shot = write_shot(tmp_path / "ids.yaml", input=stage_path, output=out, frames=[1, 2],
                      characters=[{"prim": BOX_PRIM, "sim_mesh": {"resolution": 6},
                                   "regions": [{"primvar": "region_id", "value": v,
                                                "material": {"youngs_modulus": 1e6}}
                                               for v in (1, 2, 3)]}])
    assert main(["run", str(shot), "--quiet"]) == 0
    rep = json.loads((tmp_path / "ids_out.usdc.report.json").read_text())["characters"][0]
    got = {r["value"]: r["render_points"] for r in rep["paint"]["regions"]}
    assert got[2] == 0 and got[1] + got[3] == len(P)
    assert any("no render point carries id 2" in w and "1, 3" in w for w in rep["warnings"])


def test_a_joint_named_twice_counts_once(tmp_path):
    from pipeline.config.shot import shot_from_dict
    from pipeline.shot.usd_shot import usd_characters

    stage = write_box(tmp_path / "box.usda")
    infos = []
    for joints in (["tip"], ["tip", "tip"], ["tip", "root/tip"]):
        shot = shot_from_dict({"input": str(stage), "output": str(tmp_path / "o.usdc"),
                               "characters": [{"prim": BOX_PRIM, "sim_mesh": {"resolution": 6},
                                               "regions": [{"joints": joints, "material":
                                                            {"youngs_modulus": 1e6}}]}]})
        sim = usd_characters(shot)[1][0][2]
        infos.append(sim.info["paint"]["regions"][0]["elements"])
    assert infos[0] > 0 and infos == [infos[0]] * 3


def test_the_stage_already_showing_a_result_is_named(tmp_path, capsys):
    """Simulating secondary's own output (skinning switched off) says so, instead of
    asking for a point cache's handles."""
    stage = write_box(tmp_path / "box.usda")
    first = tmp_path / "first.usdc"
    shot = write_shot(tmp_path / "a.yaml", input=stage, output=first, frames=[1, 2],
                      characters=[{"prim": BOX_PRIM, "sim_mesh": {"resolution": 6}}])
    assert main(["run", str(shot), "--quiet"]) == 0
    again = write_shot(tmp_path / "b.yaml", input=first, output=tmp_path / "second.usdc",
                       characters=[{"prim": BOX_PRIM, "sim_mesh": {"resolution": 6}}])
    assert_refused(capsys, ["run", again], names=[BOX_PRIM, "skinning is switched off",
                                                  "without that layer"], inputs=[first])


@pytest.mark.parametrize("command", ["run", "check"])
@pytest.mark.parametrize("case", ["painted 1e30", "painted 1e-30", "region 1e35",
                                  "config 1e35"])
def test_effective_moduli_are_held_to_the_configs_range(tmp_path, capsys, command, case,
                                                        no_simulation):
    """Issue 16 (10): a painted stiffness of 1e30 passed where ``youngs_modulus: 1e35``
    is refused; every element's modulus (maps, regions, dials) is checked alike."""
    P, _ = box_points()
    x = P[:, 0]
    character = {"prim": BOX_PRIM, "sim_mesh": {"resolution": 6}}
    primvars = None
    if case.startswith("painted"):
        primvars = {"secondary:stiffness": np.where(x > 0.3, float(case.split()[1]), 1.0)}
    elif case == "region 1e35":
        character["regions"] = [{"joints": ["tip"], "material": {"youngs_modulus": 1e35}}]
    else:
        character["material"] = {"youngs_modulus": 1e35}
    stage = write_box(tmp_path / "box.usda", primvars)
    out = tmp_path / "out" / "o.usdc"
    shot = write_shot(tmp_path / "s.yaml", input=stage, output=out, characters=[character])
    argv = [command, shot] + (["-q"] if command == "run" else [])
    assert_refused(capsys, argv, names=[str(shot), BOX_PRIM, "material",
                                        "too soft" if "-30" in case else "too stiff"],
                   inputs=[stage], absent=[tmp_path / "out"])
