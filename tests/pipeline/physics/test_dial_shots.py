"""The animator's dials in shots (issue 11): ``jiggle`` (Hz) and ``damping_ratio`` in a
USD shot and a reference scene, the effective values in the report, the same motion in
body sizes at 2 mm and at 2 m, and the conflicts that exit 2."""

from __future__ import annotations

import json
from pathlib import Path
import math
from dataclasses import replace

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.usd import read_points, write_skel_asset
from tests.conftest import assert_refused, assets_dir, write_shot
from tests.pipeline.paint_inputs import BOX_PRIM, box_asset

FRAMES = list(range(1, 25))


def _run(tmp_path, name, meters_per_unit=1.0, solver=None, **character):
    stage = tmp_path / f"{name}.usda"
    write_skel_asset(stage, replace(box_asset(), meters_per_unit=meters_per_unit))
    out = tmp_path / f"{name}_out.usdc"
    shot = write_shot(tmp_path / f"{name}.yaml", input=stage, output=out, solver=solver,
                      characters=[{"prim": BOX_PRIM, "sim_mesh": {"resolution": 10},
                                   **character}])
    assert main(["run", str(shot), "--quiet"]) == 0
    report = json.loads((tmp_path / f"{name}_out.usdc.report.json").read_text())
    return read_points(out, BOX_PRIM, FRAMES), report["characters"][0]


def test_jiggle_derives_the_modulus_and_reports_it(tmp_path):
    _, rep = _run(tmp_path, "j", material={"jiggle": 2.0, "damping_ratio": 0.1})
    eff = rep["material_effective"]
    assert eff["first_mode_hz"] == 2.0
    assert eff["damping_ratio"] == 0.1
    assert math.isclose(eff["stiffness_damping"], 2 * 0.1 / (2 * math.pi * 2.0))
    assert rep["material"]["jiggle"] == 2.0
    assert rep["material"]["youngs_modulus"] == eff["youngs_modulus"] > 0


def test_a_faster_jiggle_is_a_stiffer_body_by_the_square(tmp_path):
    _, slow = _run(tmp_path, "slow", material={"jiggle": 1.0})
    _, fast = _run(tmp_path, "fast", material={"jiggle": 3.0})
    ratio = fast["material_effective"]["youngs_modulus"] / \
        slow["material_effective"]["youngs_modulus"]
    assert math.isclose(ratio, 9.0, rel_tol=1e-9)
    assert fast["secondary_displacement"] and \
        max(fast["secondary_displacement"]) < max(slow["secondary_displacement"])


def test_the_same_dials_move_a_2mm_and_a_2m_body_alike(tmp_path):
    dials = {"material": {"jiggle": 2.0, "damping_ratio": 0.05}}
    tight = {"tolerance": 1e-10, "reuse_factorization": False}  # solved, not stopped early
    big, rep_big = _run(tmp_path, "big", 1.0, tight, **dials)
    small, rep_small = _run(tmp_path, "small", 1e-3, tight, **dials)
    # the same points in stage units (each body's own size): the same motion, to the
    # float32 rounding of the points (the weights' transfer breaks ties of equally near
    # render points by index, not by the rounding of their distances)
    size = float(np.linalg.norm(np.ptp(big[0], axis=0)))
    assert np.abs(big - small).max() < 1e-6 * size
    np.testing.assert_allclose(rep_small["secondary_displacement"],
                               rep_big["secondary_displacement"], rtol=1e-6, atol=1e-9)
    E_big = rep_big["material_effective"]["youngs_modulus"]
    E_small = rep_small["material_effective"]["youngs_modulus"]
    assert math.isclose(E_big / E_small, 1e6, rel_tol=1e-9)  # E ~ L^2 at one density
    assert max(rep_big["secondary_displacement"]) > 1e-3


def test_region_jiggle_is_relative_and_the_body_keeps_its_dial(tmp_path):
    _, rep = _run(tmp_path, "reg", material={"jiggle": 2.0},
                  regions=[{"joints": ["tip"], "material": {"jiggle": 6.0}}])
    E = rep["material_effective"]["youngs_modulus"]
    assert math.isclose(E["max"] / E["min"], 9.0, rel_tol=1e-9)
    assert rep["material_effective"]["first_mode_hz"] == 2.0


@pytest.mark.parametrize("character, names", [
    ({"material": {"jiggle": 2.0, "youngs_modulus": 1e5}}, ["jiggle", "youngs_modulus"]),
    ({"material": {"damping_ratio": 0.1}, "damping": 1.0}, ["damping", "damping_ratio"]),
    ({"material": {"jiggle": 2.0}, "regions": [{"joints": ["tip"],
                                                "material": {"youngs_modulus": 1e6}}]},
     ["regions[0].material", "jiggle"]),
    ({"material": {"model": "mass_spring", "jiggle": 2.0}}, ["jiggle", "tet material"]),
    ({"material": {"jiggle": -1}}, ["jiggle", "positive"]),
    ({"regions": [{"joints": ["tip"], "material": {"density": 10}}]},
     ["regions[0].material.density"]),
])
def test_dial_conflicts_exit_2_naming_the_keys(tmp_path, capsys, character, names):
    stage = tmp_path / "box.usda"
    write_skel_asset(stage, box_asset())
    out = tmp_path / "out.usdc"
    shot = write_shot(tmp_path / "s.yaml", input=stage, output=out,
                      characters=[{"prim": BOX_PRIM, "sim_mesh": {"resolution": 6},
                                   **character}])
    assert_refused(capsys, ["run", shot], names=names, inputs=[stage], absent=[out])


def test_a_characters_jiggle_replaces_an_inherited_modulus(tmp_path):
    from pipeline.config.shot import shot_from_dict

    shot = shot_from_dict({"input": "a.usd", "output": "b.usdc",
                           "defaults": {"material": {"youngs_modulus": 1e4},
                                        "damping": 2.0},
                           "characters": [{"prim": "/A", "material": {"jiggle": 3.0,
                                                                      "damping_ratio": 0.2}},
                                          {"prim": "/B", "material": {"youngs_modulus": 5e4}}]})
    a, b = shot.characters
    assert a.material.youngs_modulus is None and a.material.jiggle == 3.0
    assert a.damping == (0.0, 0.0)
    assert b.material.jiggle is None and b.material.youngs_modulus == 5e4
    assert b.damping == (2.0, 0.0)


def test_jiggle_on_a_reference_scene(tmp_path):
    sphere = assets_dir() / "complementary-dynamics-cpp" / "sphere" / "sphere.json"
    if not sphere.exists():
        pytest.skip(f"the reference scenes are not here ({sphere}); set SECONDARY_ASSETS")
    out = tmp_path / "ref.usdc"
    shot = write_shot(tmp_path / "ref.yaml", input=sphere, output=out, frames=[0, 3],
                      defaults={"material": {"jiggle": 4.0, "damping_ratio": 0.1}})
    assert main(["run", str(shot), "--quiet"]) == 0
    rep = json.loads((tmp_path / "ref.usdc.report.json").read_text())["characters"][0]
    assert rep["material_effective"]["first_mode_hz"] == 4.0
    assert rep["material"]["youngs_modulus"] > 0


def test_check_says_what_the_controls_made(tmp_path, capsys):
    from tests.pipeline.paint_inputs import box_points

    P, _ = box_points()
    stage = tmp_path / "box.usda"
    write_skel_asset(stage, box_asset(primvars={"secondary:mask": (P[:, 0] > 0) * 1.0}))
    shot = write_shot(tmp_path / "s.yaml", input=stage, output=tmp_path / "out.usdc",
                      characters=[{"prim": BOX_PRIM, "sim_mesh": {"resolution": 8},
                                   "material": {"jiggle": 2.0, "damping_ratio": 0.1},
                                   "regions": [{"joints": ["tip"],
                                                "material": {"jiggle": 4.0}}]}])
    capsys.readouterr()
    assert main(["check", str(shot)]) == 0
    out = capsys.readouterr().out
    assert f"{BOX_PRIM}: material: first mode 2 Hz" in out
    assert "damping ratio 0.1" in out
    assert "mask primvars:secondary:mask" in out and "regions[0] (joints tip)" in out
    # at this resolution the held vertices lie on the box's axis: its spin is free
    assert "rigid motion(s) of the body free" in out
    assert not (tmp_path / "out.usdc").exists()


def test_the_bundled_dials_shot_runs_on_the_demo(tmp_path):
    """shots/demo_dials.yaml, pointed at a demo cache built here (its frames cut to 6)."""
    import yaml

    from pipeline.demo.shot import build_demo_cache

    src = Path(__file__).parents[3] / "shots" / "demo_dials.yaml"
    data = yaml.safe_load(src.read_text())
    cache = tmp_path / "demo_anim.usdc"
    build_demo_cache(cache)
    data |= {"input": str(cache), "output": str(tmp_path / "dials.usdc"), "frames": [1, 6]}
    shot = tmp_path / "demo_dials.yaml"
    shot.write_text(yaml.safe_dump(data))
    assert main(["run", str(shot), "-q"]) == 0
    rep = json.loads((tmp_path / "dials.usdc.report.json").read_text())["characters"][0]
    assert rep["material_effective"]["first_mode_hz"] == 2.5
    E = rep["material_effective"]["youngs_modulus"]
    assert math.isclose(E["min"] / E["max"], (1.5 / 2.5) ** 2, rel_tol=1e-9)
    assert rep["paint"]["regions"][0]["elements"] > 0


def test_a_surface_takes_no_inherited_dial_or_region():
    """A mass_spring cape under defaults that dial a tet body (jiggle, damping_ratio,
    regions) drops them, as it drops youngs_modulus; giving them on the cape itself is
    refused at the run (above)."""
    from pipeline.config.shot import shot_from_dict

    shot = shot_from_dict({"input": "a.usd", "output": "b.usdc",
                           "defaults": {"material": {"jiggle": 2.5, "damping_ratio": 0.1},
                                        "regions": [{"joints": ["head"],
                                                     "material": {"jiggle": 8}}]},
                           "characters": [{"prim": "/Body"},
                                          {"prim": "/Cape", "material": {
                                              "model": "mass_spring",
                                              "stretch_stiffness": 200}}]})
    body, cape = shot.characters
    assert body.material.jiggle == 2.5 and body.regions
    assert cape.material.jiggle is None and cape.material.damping_ratio is None
    assert cape.regions == ()


@pytest.mark.parametrize("command", ["run", "check"])
@pytest.mark.parametrize("jiggle,region,word", [(1e-300, None, "too soft"),
                                                (1e200, None, "too stiff"),
                                                (1.0, 1e200, "regions[0].material.jiggle")])
def test_a_jiggle_beyond_any_float_modulus_exits_2(tmp_path, capsys, command, jiggle,
                                                    region, word):
    """Second probe of issue 16: ``jiggle: 1e-300`` gave a ValueError traceback and
    ``jiggle: 1e200`` (or a region's) an OverflowError, exit 1; they exit 2 naming the
    key."""
    stage = tmp_path / "box.usda"
    write_skel_asset(stage, box_asset())
    character = {"prim": BOX_PRIM, "sim_mesh": {"resolution": 6},
                 "material": {"jiggle": jiggle}}
    if region is not None:
        character["regions"] = [{"joints": ["tip"], "material": {"jiggle": region}}]
    shot = write_shot(tmp_path / "s.yaml", input=stage, output=tmp_path / "out" / "o.usdc",
                      characters=[character])
    argv = [command, shot] + (["-q"] if command == "run" else [])
    assert_refused(capsys, argv, names=[str(shot), BOX_PRIM, "jiggle", word],
                   inputs=[stage], absent=[tmp_path / "out"])
