"""Shots in a reduced subspace: config, report, the precompute cache, and refusals.

The subspace itself (constraint to 1e-10, equality with the full solve in the full
constrained space, error falling with modes) is tested in tests/secondary/subspace/;
here the pipeline around it: reference scenes and USD shots run through it, the report
says what ran, a second run loads the cache, a changed input rebuilds it, a corrupt
cache file is rebuilt and never trusted.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline import usd
from pipeline.cli import main
from pipeline.config.shot import load_shot
from pipeline.errors import InputError
from pipeline.output.report import report_path
from pipeline.shot.run import run_shot
from tests.conftest import require_asset, write_shot

#: the constraint must hold in the subspace as it does in the full space
RESIDUAL_TOL = 1e-8


def _sphere_shot(tmp_path, name="sphere", frames=(0, 9), **subspace):
    src = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    sub = {k: v for k, v in ({"modes": 6, "clusters": 40} | subspace).items() if v is not None}
    return write_shot(tmp_path / f"{name}.yaml", input=src,
                      output=tmp_path / "out" / f"{name}.usdc", frames=list(frames),
                      characters=[{"subspace": sub}])


def _character(report):
    return report["characters"][0]


def test_reference_scene_runs_in_the_subspace_and_says_so(tmp_path):
    rep = run_shot(load_shot(_sphere_shot(tmp_path)))
    c = _character(rep)
    sub = c["subspace"]
    assert sub["type"] == "skinning_eigenmodes" and sub["modes"] == 6
    assert sub["clusters"] == 40 and sub["reduced_coordinates"] > 0
    assert sub["solve"]["method"] == "local_global" and sub["cache"] == "built"
    assert sub["basis_constraint_residual"] < 1e-10
    assert len(c["reduced_change"]) == len(c["ms_per_frame"]) == 10
    assert max(c["constraint_residual"]) < RESIDUAL_TOL
    assert max(c["secondary_displacement"]) > 1e-4  # it moves
    assert all(c["converged"])
    assert "full space" not in json.dumps(c["warnings"])
    on_disk = json.loads(report_path(tmp_path / "out" / "sphere.usdc").read_text())
    assert on_disk["characters"][0]["subspace"]["key"] == sub["key"]


def test_second_run_loads_the_cache_and_gives_the_same_motion(tmp_path):
    shot = load_shot(_sphere_shot(tmp_path))
    first = _character(run_shot(shot))
    second = _character(run_shot(shot))
    assert second["subspace"]["cache"] == "loaded"
    assert second["subspace"]["key"] == first["subspace"]["key"]
    assert second["secondary_displacement"] == first["secondary_displacement"]


def test_changed_material_or_sizes_invalidate_the_cache(tmp_path):
    base = _character(run_shot(load_shot(_sphere_shot(tmp_path))))
    src = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    stiffer = write_shot(tmp_path / "stiffer.yaml", input=src, output=tmp_path / "out" /
                         "sphere.usdc", frames=[0, 9],
                         characters=[{"material": {"youngs_modulus": 3.0e6},
                                      "subspace": {"modes": 6, "clusters": 40}}])
    c = _character(run_shot(load_shot(stiffer)))
    assert c["subspace"]["cache"] == "built" and c["subspace"]["key"] != base["subspace"]["key"]
    more = _character(run_shot(load_shot(_sphere_shot(tmp_path, modes=8))))
    assert more["subspace"]["cache"] == "built"
    assert more["subspace"]["key"] not in (base["subspace"]["key"], c["subspace"]["key"])


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_a_corrupt_cache_file_is_rebuilt(tmp_path, damage):
    shot = load_shot(_sphere_shot(tmp_path))
    first = _character(run_shot(shot))
    path = tmp_path / "out" / ".secondary_cache"
    (f,) = [p for p in path.glob("*.npz") if not p.name.startswith("embedding-")]
    data = f.read_bytes()
    f.write_bytes({"truncate": data[: len(data) // 2], "garbage": b"not a zip" * 100,
                   "empty": b""}[damage])
    again = _character(run_shot(shot))
    assert again["subspace"]["cache"].startswith("rebuilt")
    assert again["secondary_displacement"] == first["secondary_displacement"]
    assert _character(run_shot(shot))["subspace"]["cache"] == "loaded"  # rewritten whole


def test_cache_folder_from_the_config_and_the_environment(tmp_path, monkeypatch):
    named = tmp_path / "named_cache"
    c = _character(run_shot(load_shot(_sphere_shot(tmp_path, cache=str(named)))))
    assert c["subspace"]["cache_file"].startswith(str(named))
    env = tmp_path / "env_cache"
    monkeypatch.setenv("SECONDARY_CACHE", str(env))
    c = _character(run_shot(load_shot(_sphere_shot(tmp_path, name="other"))))
    assert c["subspace"]["cache_file"].startswith(str(env))


def test_more_modes_come_closer_to_the_full_solve(tmp_path):
    src = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    full = write_shot(tmp_path / "full.yaml", input=src, output=tmp_path / "full.usdc",
                      frames=[0, 14])
    ref = np.array(_character(run_shot(load_shot(full)))["secondary_displacement"])
    errs = []
    for modes in (2, 12):
        shot = _sphere_shot(tmp_path, name=f"m{modes}", frames=(0, 14), modes=modes,
                            clusters=181)
        got = np.array(_character(run_shot(load_shot(shot)))["secondary_displacement"])
        errs.append(np.linalg.norm(got - ref) / np.linalg.norm(ref))
    assert errs[1] < errs[0]


def test_full_modes_join_the_basis_and_the_report_says_so(tmp_path):
    """Pass: ``full_modes: 3`` gives 27 more reduced coordinates than the same subspace
    without (the x, y and z fields of each mode, each in three directions), under its
    own cache key, with the constraint kept; the report names the count."""
    plain = _character(run_shot(load_shot(_sphere_shot(tmp_path, name="plain"))))
    full = _character(run_shot(load_shot(_sphere_shot(tmp_path, name="full", full_modes=3))))
    assert full["subspace"]["full_modes"] == 3 and "full_modes" not in plain["subspace"]
    assert full["subspace"]["reduced_coordinates"] == \
        plain["subspace"]["reduced_coordinates"] + 27
    assert full["subspace"]["key"] != plain["subspace"]["key"]
    assert max(full["constraint_residual"]) < RESIDUAL_TOL


def test_linear_modes_run_with_newton(tmp_path):
    rep = run_shot(load_shot(_sphere_shot(tmp_path, type="linear_modes", clusters=None)))
    sub = _character(rep)["subspace"]
    assert sub["type"] == "linear_modes" and sub["solve"]["method"] == "newton"
    assert "clusters" not in sub
    assert max(_character(rep)["constraint_residual"]) < RESIDUAL_TOL


@pytest.mark.parametrize("subspace, key", [
    ({"type": "linear_modes", "clusters": 10}, "clusters"),
    ({"type": "modal"}, "type"),
    ({"modes": 0}, "modes"),
    ({"type": "linear_modes", "clusters": None, "method": "local_global"}, "method"),
    ({"mode": 4}, "mode"),
    ({"full_modes": -1}, "full_modes"),
    ({"full_modes": 1.5}, "full_modes"),
    ({"type": "linear_modes", "clusters": None, "full_modes": 2}, "full_modes"),
])
def test_bad_subspace_keys_exit_2_naming_the_key(tmp_path, subspace, key, capsys):
    path = _sphere_shot(tmp_path, **subspace)
    with pytest.raises(InputError, match=key):
        load_shot(path)
    assert main(["check", str(path)]) == 2
    assert "subspace" in capsys.readouterr().err


def test_usd_shot_in_a_subspace(tmp_path):
    from pipeline.demo.shot import build_demo_cache

    cache = tmp_path / "demo_anim.usdc"
    prim = build_demo_cache(cache)
    shot = write_shot(tmp_path / "demo.yaml", input=cache, output=tmp_path / "out.usdc",
                      frames=[1, 8],
                      characters=[{"prim": prim, "sim_mesh": {"type": "voxel", "resolution": 6},
                                   "subspace": {"modes": 4, "clusters": 20}}])
    c = _character(run_shot(load_shot(shot)))
    assert c["subspace"]["modes"] == 4 and max(c["constraint_residual"]) < RESIDUAL_TOL
    assert (tmp_path / "out.usdc").exists()


def test_an_error_budget_picks_the_smallest_configuration_that_meets_it(tmp_path):
    src = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    shot = write_shot(tmp_path / "budget.yaml", input=src, output=tmp_path / "b.usdc",
                      frames=[0, 19],
                      characters=[{"subspace": {"error": 0.15, "calibration_frames": 12}}])
    sub = _character(run_shot(load_shot(shot)))["subspace"]
    chosen = sub["chosen_by_error"]
    assert chosen["choice"] == "calibrated" and chosen["met"]
    assert chosen["calibration_error"] <= 0.15 and chosen["calibration_frames"] == 12
    tried = chosen["tried"]
    assert all(t["error"] > 0.15 for t in tried[:-1]) and tried[-1]["error"] <= 0.15
    assert (sub["modes"], sub["clusters"]) == (tried[-1]["modes"], tried[-1]["clusters"])
    again = _character(run_shot(load_shot(shot).with_overrides(
        output=tmp_path / "again.usdc")))["subspace"]
    assert again["chosen_by_error"]["choice"].startswith("reused")
    assert again["modes"] == sub["modes"] and again["cache"] == "loaded"
    # the first run simulates with the solver the calibration built and ran; the second
    # with one loaded afresh: the same points
    first, second = (usd.rendered_points(tmp_path / n)[1] for n in ("b.usdc", "again.usdc"))
    assert first.keys() == second.keys()
    for prim in first:
        np.testing.assert_array_equal(first[prim], second[prim])


def test_error_and_modes_are_exclusive(tmp_path):
    with pytest.raises(InputError, match="either 'error' or 'modes'"):
        load_shot(_sphere_shot(tmp_path, error=0.1))


def test_the_full_space_check_indicates_corrects_and_warns_over_budget(tmp_path):
    shot = load_shot(_sphere_shot(tmp_path, name="checked", check_every=3, check_correct=True))
    c = _character(run_shot(shot))
    ind = c["subspace_indicator"]
    assert len(ind) == 10 and [i for i, v in enumerate(ind) if v is not None] == [2, 5, 8]
    assert all(0.0 <= v < 1.0 for v in ind if v is not None)
    assert c["subspace_indicator_worst"]["indicator"] == max(v for v in ind if v is not None)
    assert c["subspace"]["full_check"] == {"every": 3, "correct": True, "threshold": None}
    assert c["subspace"]["solve"]["gap_correction"] is True
    plain = _character(run_shot(load_shot(_sphere_shot(tmp_path, name="plain"))))
    assert "subspace_indicator" not in plain
    assert c["secondary_displacement"] != plain["secondary_displacement"]  # it corrects


def test_the_cubature_correction_can_be_turned_off(tmp_path):
    on = _character(run_shot(load_shot(_sphere_shot(tmp_path, name="on"))))
    off = _character(run_shot(load_shot(_sphere_shot(tmp_path, name="off",
                                                     cubature_correction="none"))))
    assert off["subspace"]["solve"]["gap_correction"] is False
    assert "stiffness gap" in on["subspace"]["energy"]
    assert "stiffness gap" not in off["subspace"]["energy"]
    assert off["subspace"]["key"] == on["subspace"]["key"]  # the cache does not hold it
    assert off["secondary_displacement"] != on["secondary_displacement"]


def test_a_correction_without_the_check_is_refused(tmp_path):
    with pytest.raises(InputError, match="check_every"):
        load_shot(_sphere_shot(tmp_path, name="bad", check_correct=True))
