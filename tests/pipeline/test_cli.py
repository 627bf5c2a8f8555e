"""End-to-end tests of the ``secondary`` command line (``pipeline.cli.main``).

Exit codes (docs/cli.md): 0 success, 1 a failed check, 2 bad input or config (the message
names the file and the key or prim), 3 a numerical failure. Every output goes under
``tmp_path``; third-party inputs come from ../shared/assets through ``require_asset`` and
are hashed before and after.
"""

from __future__ import annotations

import functools
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from pipeline import usd
from pipeline.cli import main
from pipeline.output.report import report_path
from tests.conftest import require_asset, sha256, write_shot

REPO = Path(__file__).resolve().parents[2]
#: the commands built so far (DESIGN.md also plans batch and preview)
COMMANDS = ["run", "check", "demo", "compare", "bench"]






def files_under(d: Path) -> list:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*")) if d.exists() else []


def rigged_simple() -> Path:
    return require_asset("usd-wg", "RiggedSimple", "RiggedSimple.usdz")


def sphere() -> Path:
    return require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")


# ------------------------------------------------------------------------------------------
# --help
# ------------------------------------------------------------------------------------------


def test_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("run", "check", "demo"):
        assert cmd in out


@pytest.mark.parametrize("cmd", COMMANDS)
def test_help_on_every_command(capsys, cmd):
    """docs/cli.md: ``--help`` on every command."""
    with pytest.raises(SystemExit) as e:
        main([cmd, "--help"])
    captured = capsys.readouterr()
    assert e.value.code == 0, captured.err
    assert cmd in captured.out and "usage" in captured.out.lower()


def test_no_command_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        main([])
    assert e.value.code == 2
    assert "usage" in capsys.readouterr().err.lower()


# ------------------------------------------------------------------------------------------
# secondary check
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["reference", "usd"])
def test_check_good_config(tmp_path, capsys, which):
    src = sphere() if which == "reference" else rigged_simple()
    digest = sha256(src)
    out = tmp_path / "out" / "o.usdc"
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=out, frames=[1, 5])
    assert main(["check", str(shot)]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip(), "check printed nothing"
    assert "shot.yaml" in captured.out and "ok" in captured.out
    if which == "usd":
        assert "/RiggedSimple/Geom/Z_UP/Armature/Bone_3/Cylinder_2" in captured.out
    assert "5 frames" in captured.out
    assert not (tmp_path / "out").exists(), "check wrote an output"
    assert sha256(src) == digest


def test_check_resolves_relative_paths_against_the_yaml(tmp_path, capsys, monkeypatch):
    src = sphere()
    shots = tmp_path / "shots"
    shots.mkdir()
    copy = tmp_path / "scenes" / "sphere"
    shutil.copytree(src.parent, copy)
    shot = write_shot(shots / "shot.yaml", input="../scenes/sphere/sphere.json",
                      output="../out/o.usdc")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["check", str(shot)]) == 0
    out = capsys.readouterr().out
    assert str(copy / "sphere.json") in out
    assert str(tmp_path / "out" / "o.usdc") in out


@pytest.mark.parametrize("case", ["unknown key", "missing input", "missing prim",
                                  "missing config", "not yaml", "bad frames"])
def test_check_bad_config_exits_2(tmp_path, capsys, case):
    shot = tmp_path / "shot.yaml"
    names = ["shot.yaml"]
    if case == "unknown key":
        write_shot(shot, input=sphere(), output=tmp_path / "o.usdc", solvre={"tolerance": 1e-6})
        names += ["solvre", "'solver'"]
    elif case == "missing input":
        write_shot(shot, input=tmp_path / "nope.usdc", output=tmp_path / "o.usdc")
        names += ["input"]
    elif case == "missing prim":
        write_shot(shot, input=rigged_simple(), output=tmp_path / "o.usdc",
                   characters=[{"prim": "/RiggedSimple/Nope"}])
        names = ["RiggedSimple.usdz", "/RiggedSimple/Nope"]
    elif case == "missing config":
        names = [str(shot)]
    elif case == "not yaml":
        shot.write_text("input: [unclosed\n")
    else:
        write_shot(shot, input=sphere(), output=tmp_path / "o.usdc", frames=[5, 1])
        names += ["frames"]
    assert main(["check", str(shot)]) == 2
    err = capsys.readouterr().err
    for name in names:
        assert name in err, f"{name!r} not in {err!r}"
    assert "Traceback" not in err
    assert not (tmp_path / "o.usdc").exists()


@pytest.mark.parametrize("output", ["o.abc", "INPUT"])
def test_check_rejects_an_output_that_run_cannot_write(tmp_path, capsys, output):
    cache = tmp_path / "in.usda"
    shutil.copy(require_asset("openusd", "skinnedArm.usda"), cache)
    out = cache if output == "INPUT" else tmp_path / output
    shot = write_shot(tmp_path / "shot.yaml", input=cache, output=out)
    assert main(["check", str(shot)]) == 2
    assert "output" in capsys.readouterr().err


@pytest.mark.parametrize("which", ["usd", "reference"])
def test_run_rejects_an_unwritable_output_before_simulating(tmp_path, capsys, no_simulation,
                                                            which):
    src = rigged_simple() if which == "usd" else sphere()
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=tmp_path / "o.abc")
    assert main(["run", str(shot), "-q"]) == 2
    assert "o.abc" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------
# secondary run
# ------------------------------------------------------------------------------------------


def test_run_honours_frames_and_out(tmp_path, capsys):
    src = rigged_simple()
    digest = sha256(src)
    config_out = tmp_path / "config_out" / "from_config.usdc"
    # outside_range: rig: the frames outside --frames keep the rig's motion, checked below
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=config_out, frames=[1, 50],
                      outside_range="rig")
    out = tmp_path / "cli_out" / "custom.usda"
    assert main(["run", str(shot), "--frames", "5:9", "--out", str(out), "-q"]) == 0
    captured = capsys.readouterr()
    assert str(out) in captured.out, "the summary names the output"
    assert sha256(src) == digest
    assert not config_out.parent.exists(), "the config's output was written despite --out"
    assert files_under(out.parent) == ["custom.usda", "custom.usda.report.json"]
    assert out.read_bytes().startswith(b"#usda")

    rep = json.loads(report_path(out).read_text())
    assert rep["frames"] == [5.0, 9.0]
    assert Path(rep["output"]) == out
    (c,) = rep["characters"]
    for key in ("ms_per_frame", "newton_iterations", "constraint_residual",
                "secondary_displacement"):
        assert len(c[key]) == 5, key
    assert max(c["constraint_residual"]) < 1e-8
    assert max(c["secondary_displacement"]) > 0

    stage = Usd.Stage.Open(str(out))
    prim = c["prim"]
    samples = UsdGeom.Mesh(stage.GetPrimAtPath(prim)).GetPointsAttr().GetTimeSamples()
    assert {5.0, 6.0, 7.0, 8.0, 9.0} <= set(samples)
    # only frames 5..9 carry secondary motion: the others are the primary motion
    (ch,), _ = usd.read_characters(src, prims=[prim])
    local = usd.read_points(out, prim, ch.frames)
    primary = usd.world_to_local(ch.primary_points, ch.mesh_to_world)
    dev = np.abs(local - primary).max(axis=(1, 2)) / ch.extent_diagonal
    inside = (ch.frames >= 5) & (ch.frames <= 9)
    assert (dev[~inside] < 1e-6).all()
    assert dev[inside][1:].min() > 1e-6


def test_run_frames_on_a_reference_scene(tmp_path, capsys):
    shot = write_shot(tmp_path / "shot.yaml", input=sphere(), output=tmp_path / "a.usdc")
    out = tmp_path / "b.usdc"
    assert main(["run", str(shot), "--frames", "3:7", "--out", str(out), "-q"]) == 0
    rep = json.loads(report_path(out).read_text())
    assert rep["frames"] == [3.0, 7.0]
    assert len(rep["characters"][0]["secondary_displacement"]) == 5
    stage = Usd.Stage.Open(str(out))
    (mesh,) = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert UsdGeom.Mesh(mesh).GetPointsAttr().GetTimeSamples() == [3.0, 4.0, 5.0, 6.0, 7.0]
    assert not (tmp_path / "a.usdc").exists()


def test_run_relative_out_is_relative_to_the_working_directory(tmp_path, capsys, monkeypatch):
    shot = write_shot(tmp_path / "shots" / "shot.yaml", input=sphere(), output="o.usdc")
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    assert main(["run", str(shot), "--frames", "0:2", "--out", "sub/x.usdc", "-q"]) == 0
    assert files_under(cwd) == ["sub", "sub/x.usdc", "sub/x.usdc.report.json"]
    assert not (tmp_path / "shots" / "o.usdc").exists()


def test_run_shows_progress_unless_quiet(tmp_path, capsys):
    shot = write_shot(tmp_path / "shot.yaml", input=sphere(), output=tmp_path / "o.usdc",
                      frames=[0, 4])
    assert main(["run", str(shot)]) == 0
    assert "5/5 frames" in capsys.readouterr().err
    assert main(["run", str(shot), "-q"]) == 0
    assert "frames" not in capsys.readouterr().err


@pytest.mark.parametrize("frames", ["5-9", "9:5", "a:b", "1:2:3"])
def test_run_bad_frames_argument_is_a_usage_error(tmp_path, capsys, frames):
    shot = write_shot(tmp_path / "shot.yaml", input=sphere(), output=tmp_path / "o.usdc")
    with pytest.raises(SystemExit) as e:
        main(["run", str(shot), "--frames", frames])
    assert e.value.code == 2
    assert "--frames" in capsys.readouterr().err
    assert not (tmp_path / "o.usdc").exists()


@pytest.mark.parametrize("which, frames", [("usd", "40:80"), ("reference", "2.5:4")])
def test_run_frames_outside_the_input_exit_2(tmp_path, capsys, which, frames):
    src = rigged_simple() if which == "usd" else sphere()
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=tmp_path / "out" / "o.usdc")
    assert main(["run", str(shot), "--frames", frames, "-q"]) == 2
    assert "frames" in capsys.readouterr().err
    assert files_under(tmp_path / "out") == []


def test_run_numerical_failure_exits_3_and_writes_nothing(tmp_path, capsys, monkeypatch):
    from secondary.solver import SimulationError, Solver

    calls = []
    real_step = Solver.step

    def step(self, u_r):
        calls.append(1)
        if len(calls) == 3:
            raise SimulationError("NaN energy even with 16 substeps")
        return real_step(self, u_r)

    monkeypatch.setattr(Solver, "step", step)
    shot = write_shot(tmp_path / "shot.yaml", input=sphere(), output=tmp_path / "out" / "o.usdc",
                      frames=[0, 5])
    assert main(["run", str(shot), "-q"]) == 3
    err = capsys.readouterr().err
    assert "/sphere" in err and "frame 2" in err and "NaN" in err
    assert files_under(tmp_path / "out") == []


def test_run_over_a_previous_output_replaces_it(tmp_path, capsys):
    shot = write_shot(tmp_path / "shot.yaml", input=sphere(), output=tmp_path / "o.usdc")
    assert main(["run", str(shot), "--frames", "0:3", "-q"]) == 0
    assert main(["run", str(shot), "--frames", "0:5", "-q"]) == 0
    rep = json.loads(report_path(tmp_path / "o.usdc").read_text())
    assert rep["frames"] == [0.0, 5.0]
    layer = Sdf.Layer.FindOrOpen(str(tmp_path / "o.usdc"))
    stage = Usd.Stage.Open(layer)
    (mesh,) = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(UsdGeom.Mesh(mesh).GetPointsAttr().GetTimeSamples()) == 6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.usdc", "o.usdc.report.json",
                                                         "shot.yaml"]


# ------------------------------------------------------------------------------------------
# secondary demo
# ------------------------------------------------------------------------------------------


def test_demo(tmp_path, capsys, monkeypatch):
    """``secondary demo --out DIR`` builds the demo cache and runs the demo shot into DIR,
    writing nothing anywhere else (the test runs a copy of ``shots/demo.yaml`` from
    tmp_path to be sure of it)."""
    import pipeline.demo.shot as demo_shot

    shots = tmp_path / "shots"
    shots.mkdir()
    shutil.copy(demo_shot.DEMO_SHOT, shots / "demo.yaml")
    monkeypatch.setattr(demo_shot, "run_demo",
                        functools.partial(demo_shot.run_demo, shot_path=shots / "demo.yaml"))
    out = tmp_path / "demo_out"
    assert main(["demo", "--out", str(out), "-q"]) == 0
    captured = capsys.readouterr()
    assert "wrote" in captured.out and str(out) in captured.out
    expected = ["demo_anim.usdc", "demo_preview.mp4", "demo_secondary.usdc",
                "demo_secondary.usdc.report.json"]
    try:
        import imageio_ffmpeg  # noqa: F401
        import numba  # noqa: F401
    except ImportError:  # without the preview extra the demo says so and skips it
        expected.remove("demo_preview.mp4")
        assert "no preview" in captured.err and "secondary[preview]" in captured.err
    else:
        assert "demo_preview.mp4" in captured.out
    assert files_under(out) == expected
    assert files_under(shots) == ["demo.yaml"]

    rep = json.loads(report_path(out / "demo_secondary.usdc").read_text())
    assert rep["frames"] == [1.0, 48.0]
    (c,) = rep["characters"]
    assert c["prim"] == "/Demo/blob"
    assert len(c["secondary_displacement"]) == 48
    assert all(c["converged"])
    assert max(c["constraint_residual"]) < 1e-8
    assert 1e-3 < max(c["secondary_displacement"]) < 1.0, "the ears and belly follow through"

    stage = Usd.Stage.Open(str(out / "demo_secondary.usdc"))
    attr = UsdGeom.Mesh(stage.GetPrimAtPath("/Demo/blob")).GetPointsAttr()
    assert attr.GetTimeSamples() == [float(f) for f in range(1, 49)]
    assert np.isfinite(np.asarray(attr.Get(24.0))).all()
