"""``secondary bench``: the full-space reference, the tolerance table and the subspace sweep.

Small runs only (the sphere scene's first frames, and the demo character on a coarse
voxel lattice); the numbers on the real scenes are in bench/README.md.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from pipeline.bench.run import BenchSettings, run_bench
from pipeline.bench.measures import render_error
from pipeline.bench.plot import MISSING_MATPLOTLIB, plot_cases
from pipeline.cli import main
from tests.conftest import require_asset, write_shot

#: what every subspace row of the results file has
SUBSPACE_COLUMNS = (
    "config", "type", "modes", "clusters", "reduced_coordinates", "solve", "rig_input",
    "precompute_s", "cached_precompute_s", "ms_solve_median", "ms_solve_p90",
    "ms_with_map_median", "ms_with_map_p90", "iterations_mean", "iterations_max",
    "converged_frames", "frames", "err", "err_first_10_frames", "max_deviation_over_size",
    "max_constraint_residual", "render_map_bytes")

#: what every full-space row has (the old tolerance table's columns among them)
FULL_COLUMNS = (
    "config", "type", "tolerance", "reference", "shot_settings", "ms_per_frame",
    "ms_per_frame_median", "ms_solve_median", "ms_solve_p90", "ms_with_map_median",
    "ms_with_map_p90", "newton_iterations_per_frame", "max_newton_iterations",
    "converged_frames", "frames", "error", "err", "err_first_10_frames",
    "max_deviation_over_size", "max_constraint_residual")

SPHERE_FRAMES = 8


def _sphere_args(out, *extra):
    return ["bench", "--scene", "sphere", "--frames", str(SPHERE_FRAMES), "--modes", "4,16",
            "--clusters", "100", "--subspace-type", "skinning_eigenmodes",
            "--tolerances", "1e-3", "--repeats", "1", "--out", str(out), *extra]


@pytest.fixture(scope="module")
def sphere_run(tmp_path_factory):
    require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    out = tmp_path_factory.mktemp("bench")
    assert main(_sphere_args(out)) == 0
    return out, json.loads((out / "bench_sphere.json").read_text())


def _rows(data, kind):
    (case,) = data["cases"]
    return [r for r in case["rows"] if (r["type"] == "full") == (kind == "full")]


def test_every_row_has_every_column(sphere_run):
    _, data = sphere_run
    subspace, full = _rows(data, "subspace"), _rows(data, "full")
    assert [r["config"] for r in subspace] == ["eig 4x100", "eig 16x100"]
    for r in subspace:
        assert not [c for c in SUBSPACE_COLUMNS if c not in r], r["config"]
        assert r["frames"] == SPHERE_FRAMES and r["clusters"] == 100
        assert r["rig_input"] == "parameters"
        assert 0 < r["ms_solve_median"] <= r["ms_solve_p90"]
        assert r["ms_solve_median"] <= r["ms_with_map_median"]
        assert r["precompute_s"] > 0 and r["cached_precompute_s"] > 0
    # the reference, the table's tolerance and the shot's own (1e-6)
    assert [r["tolerance"] for r in full] == [1e-9, 1e-3, 1e-6]
    for r in full:
        assert not [c for c in FULL_COLUMNS if c not in r], r["config"]
    assert data["cases"][0]["pareto"]


def test_errors_are_finite_and_bounded(sphere_run):
    _, data = sphere_run
    # (the reference's own errors are zero by definition: it is what the others are
    # measured against)
    for r in (r for r in data["cases"][0]["rows"] if not r.get("reference")):
        for key in ("err", "err_first_10_frames", "max_deviation_over_size"):
            assert r[key] is not None and math.isfinite(r[key]) and 0.0 <= r[key] <= 2.0, \
                (r["config"], key, r[key])
    for r in _rows(data, "subspace"):
        assert r["err"] > 0  # 16 or fewer modes cannot be exact
        assert r["max_constraint_residual"] < 1e-8


def test_full_space_at_default_settings_is_close_and_more_modes_are_better(sphere_run):
    _, data = sphere_run
    (own,) = [r for r in _rows(data, "full") if r["shot_settings"]]
    assert own["err"] < 1e-3
    (reference,) = [r for r in _rows(data, "full") if r["reference"]]
    # the reference is the tightest solve of the table, converged on every frame
    assert reference["tolerance"] < min(r["tolerance"] for r in _rows(data, "full")
                                        if not r["reference"])
    assert reference["converged_frames"] == reference["frames"] == SPHERE_FRAMES
    assert reference["max_constraint_residual"] < 1e-8
    by_name = {r["config"]: r for r in _rows(data, "subspace")}
    assert by_name["eig 16x100"]["err"] < 0.5 * by_name["eig 4x100"]["err"]


def test_a_rerun_reads_the_cached_reference(sphere_run, capsys):
    out, first = sphere_run
    ref_files = sorted((out / "cache").glob("reference_*.npz"))
    assert len(ref_files) == 1
    mtime = ref_files[0].stat().st_mtime_ns
    assert main(_sphere_args(out, "--subspace-type", "none", "--tolerances", "none")) == 0
    assert "the full-space reference" not in capsys.readouterr().out
    assert ref_files[0].stat().st_mtime_ns == mtime
    again = json.loads((out / "bench_sphere.json").read_text())
    assert again["cases"][0]["reference"]["cached"] is True
    assert not _rows(again, "subspace")
    own = [r for r in _rows(again, "full") if r["shot_settings"]]
    old = [r for r in _rows(first, "full") if r["shot_settings"]]
    assert own[0]["err"] == pytest.approx(old[0]["err"], rel=1e-6, abs=1e-12)


def test_without_matplotlib_it_says_how_to_get_the_plot(sphere_run, monkeypatch):
    out, data = sphere_run
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib fails
    assert plot_cases(data["cases"], out / "none.png") is None
    said = []
    run_bench(scenes=["sphere"], settings=BenchSettings(frames=SPHERE_FRAMES, types=(),
                                                        tolerances=()),
              out=out / "nomatplotlib", echo=said.append)
    assert MISSING_MATPLOTLIB in said


def test_the_error_measure():
    rng = np.random.default_rng(0)
    ref = rng.normal(size=(5, 7, 3))
    e = render_error(1.1 * ref, ref, size=2.0)
    assert e["err"] == pytest.approx(0.1) and e["err_first_10_frames"] == pytest.approx(0.1)
    assert e["max_deviation_over_size"] == pytest.approx(
        0.1 * np.max(np.linalg.norm(ref, axis=2)) / 2.0)
    late = ref.copy()
    late[4] += 1.0  # only the last frame is off: the whole-shot error sees it
    assert render_error(late, ref, 1.0)["err"] > 0.1
    assert render_error(np.zeros_like(ref), np.zeros_like(ref), 1.0)["err"] == 0.0


def test_bad_lists_are_usage_errors(capsys):
    for args in (["--modes", "4,x"], ["--clusters", "0"], ["--subspace-type", "pca"]):
        with pytest.raises(SystemExit) as e:
            main(["bench", *args])
        assert e.value.code == 2
    assert "pca" in capsys.readouterr().err


def test_a_usd_shot(tmp_path):
    from pipeline.demo.shot import build_demo_cache

    cache = tmp_path / "demo_anim.usdc"
    prim = build_demo_cache(cache)
    shot = write_shot(tmp_path / "demo_small.yaml", name="demo_small", input=cache.name,
                      output="demo_small_secondary.usdc",
                      characters=[{"prim": prim, "material": {"model": "arap",
                                                              "youngs_modulus": 2.0e4,
                                                              "poisson_ratio": 0.45},
                                   "sim_mesh": {"type": "voxel", "resolution": 6}}])
    out = tmp_path / "results"
    assert main(["bench", str(shot), "--frames", "10", "--modes", "4", "--clusters", "10",
                 "--tolerances", "none", "--repeats", "1", "--out", str(out)]) == 0
    data = json.loads((out / "bench_demo_small.json").read_text())
    (case,) = data["cases"]
    assert case["character"] == prim and case["frames"] == 10
    assert case["rig_input"] == "parameters"  # a UsdSkel rig: u_r = J p - X exactly
    configs = {r["config"]: r for r in case["rows"]}
    assert {"eig 4x10", "lin 4"} <= set(configs)
    for name in ("eig 4x10", "lin 4"):
        assert 0.0 <= configs[name]["err"] <= 2.0
    (own,) = [r for r in case["rows"] if r.get("shot_settings")]
    assert own["err"] < 1e-3
    assert not (tmp_path / "demo_small_secondary.usdc").exists()  # nothing is written there
