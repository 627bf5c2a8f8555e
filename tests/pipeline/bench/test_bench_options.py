"""``secondary bench`` options for how a subspace is solved: ``--constraint``, ``--method``
and ``--iterations`` (the sweep's names, the settings each configuration is solved with,
and a small run on the sphere)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from pipeline.bench.run import BenchSettings
from pipeline.bench.subspace import Configuration, configurations, reduced_settings
from pipeline.cli import main
from pipeline.errors import InputError
from secondary.materials import ARAP, StableNeoHookean
from tests.conftest import require_asset


def test_the_sweep_crosses_the_options_and_names_what_differs():
    configs = configurations(("skinning_eigenmodes", "linear_modes"), (4,), (10, 500), 100,
                             constraints=("basis", "weights"), methods=(None, "newton"),
                             iterations=(None, 3))
    names = [c.name for c in configs]
    assert len(names) == len(set(names)) == 2 * 2 * 2 * 2 + 2
    assert names[0] == "eig 4x10" and "eig 4x100 weights newton 3it" in names  # K capped
    assert [n for n in names if n.startswith("lin")] == ["lin 4", "lin 4 3it"]
    assert Configuration("skinning_eigenmodes", 4, 10, "weights").spec().constraint == "weights"
    full = configurations(("skinning_eigenmodes", "linear_modes"), (4,), (10,), 100,
                          full_modes=(0, 8))
    assert [c.name for c in full] == ["eig 4x10", "eig 4x10 +8full", "lin 4"]
    assert full[1].spec().full_modes == 8 and full[2].full_modes == 0


def _case(material, own=None):
    return SimpleNamespace(shot_subspace=own, character=SimpleNamespace(material=material))


def test_the_configuration_decides_the_solve_before_the_shot():
    arap, neo = ARAP(k=1e5), StableNeoHookean(mu=1e5, lam=1e6)
    eig = Configuration("skinning_eigenmodes", 4, 10)
    assert reduced_settings(_case(arap), eig).method == "local_global"
    assert reduced_settings(_case(neo), eig).method == "newton"
    own = SimpleNamespace(method="newton", iterations=7, tolerance=1e-5, max_iterations=50)
    rs = reduced_settings(_case(arap, own), eig)
    assert (rs.method, rs.iterations, rs.tolerance) == ("newton", 7, 1e-5)
    rs = reduced_settings(_case(arap, own),
                          Configuration("skinning_eigenmodes", 4, 10, method="local_global",
                                        iterations=3))
    assert (rs.method, rs.iterations, rs.max_iterations) == ("local_global", 3, 50)
    lin = Configuration("linear_modes", 4, method="local_global", iterations=2)
    rs = reduced_settings(_case(arap), lin)
    assert (rs.method, rs.cubature, rs.iterations) == ("newton", "all_tets", 2)


@pytest.mark.parametrize("args", [["--iterations", "0"], ["--iterations", "x"],
                                  ["--method", "lg"], ["--constraint", "rig"]])
def test_bad_option_values_are_usage_errors(args, capsys):
    with pytest.raises(SystemExit) as e:
        main(["bench", *args])
    assert e.value.code == 2
    assert args[1] in capsys.readouterr().err


def test_bad_settings_name_the_option():
    for kwargs, key in (({"constraints": ("rig",)}, "--constraint"),
                        ({"methods": ("lg",)}, "--method"),
                        ({"iterations": (0,)}, "--iterations")):
        with pytest.raises(InputError) as e:
            BenchSettings(**kwargs)
        assert key in str(e.value) or getattr(e.value, "key", None) == key


def test_a_sphere_run_with_both_constraints_and_fixed_iterations(tmp_path):
    require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    out = tmp_path / "bench"
    assert main(["bench", "--scene", "sphere", "--frames", "4", "--modes", "4", "--clusters",
                 "10", "--subspace-type", "skinning_eigenmodes", "--constraint",
                 "basis,weights", "--method", "newton", "--iterations", "tolerance,2",
                 "--tolerances", "none", "--repeats", "1", "--out", str(out)]) == 0
    (case,) = json.loads((out / "bench_sphere.json").read_text())["cases"]
    rows = {r["config"]: r for r in case["rows"] if r["type"] != "full"}
    assert set(rows) == {"eig 4x10 newton", "eig 4x10 newton 2it", "eig 4x10 weights newton",
                         "eig 4x10 weights newton 2it"}
    for name, r in rows.items():
        assert r["solve"]["method"] == "newton"
        assert r["constraint"] == ("weights" if "weights" in name else "basis")
        assert (r["solve"]["iterations"] == 2) == name.endswith("2it")
        if name.endswith("2it"):
            assert r["iterations_max"] <= 2
        assert r["max_constraint_residual"] < 1e-8
    # the two constraints are two different subspaces
    assert rows["eig 4x10 newton"]["err"] != rows["eig 4x10 weights newton"]["err"]


def test_the_anatomy_columns_and_the_correction_rows(tmp_path):
    require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    from pipeline.bench.run import BenchSettings, run_bench
    res = run_bench(scenes=["sphere"], settings=BenchSettings(
        frames=8, types=("skinning_eigenmodes",), modes=(4,), clusters=(20,),
        corrections=("gap", "none"), checks=(0, 4), tolerances=(), repeats=1),
        out=tmp_path / "bench", echo=None)
    case = res["sphere"]["cases"][0]
    assert case["reference"]["err_one_frame_later"] > 0
    # the full solve's own sensitivity: 0.1% stiffer moves the motion, but by far less
    # than a frame's shift
    sens = case["reference"]["sensitivity"]
    assert sens["moduli_change"] == 1e-3
    assert 0 < sens["err_first_10_frames"] <= sens["err"] * 10
    assert 0 < sens["err"] < 0.1 * case["reference"]["err_one_frame_later"]
    rows = {r["config"]: r for r in case["rows"] if r.get("type") == "skinning_eigenmodes"}
    assert {"eig 4x20", "eig 4x20 nogap", "eig 4x20 check4", "eig 4x20 nogap check4"} <= set(rows)
    plain = rows["eig 4x20"]
    for key in ("floor", "one_step", "amplitude_ratio", "lag_frames", "err_aligned"):
        assert key in plain
    assert 0 <= plain["floor"] <= plain["err"] + 1e-12
    assert rows["eig 4x20 check4"]["checked_frames"] == 2
    assert rows["eig 4x20"]["solve"]["gap_correction"] is True
    assert rows["eig 4x20 nogap"]["solve"]["gap_correction"] is False


from tests.conftest import assert_refused  # noqa: E402


@pytest.mark.parametrize("flag", ["--reference-tolerance", "--tolerances"])
def test_bench_refuses_nan_and_infinite_newton_tolerances(capsys, tmp_path, flag):
    assert_refused(capsys, ["bench", "--scene", "sphere", "--frames", "1", flag, "inf",
                            "--out", tmp_path / "b"], names=[flag], absent=[tmp_path / "b"])
