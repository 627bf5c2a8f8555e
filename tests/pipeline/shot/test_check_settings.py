"""What ``secondary check`` says and refuses about a character's settings (issue 16):
the substeps the run will take, and a ``max_time_step`` beyond ``max_substeps``."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.shot.check import check_shot
from secondary.solver import SolverSettings
from tests.conftest import assert_refused
from tests.pipeline.inputs import DEMO_PRIM, coarse_demo_shot, write_demo

@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    return write_demo(tmp_path_factory.mktemp("demo") / "anim.usdc")


_shot = coarse_demo_shot


@pytest.mark.parametrize("command", ["run", "check"])
@pytest.mark.parametrize("max_time_step", [1e-300, 5e-324, 1e-3])
def test_a_max_time_step_beyond_max_substeps_is_refused_naming_both_keys(
        tmp_path, capsys, demo, command, max_time_step, no_simulation):
    """Issue 16 (4): 1e-300 s was accepted, about 4e298 substeps: the run never left
    frame 1. At 24 fps 1e-3 s needs 42 substeps, over the default 16."""
    shot = _shot(tmp_path, demo, max_time_step=max_time_step)
    argv = [command, shot] + (["-q"] if command == "run" else [])
    assert_refused(capsys, argv, names=[str(shot), DEMO_PRIM, "max_time_step",
                                        "max_substeps"], absent=[tmp_path / "out"])


def test_a_max_time_step_within_max_substeps_runs(tmp_path, demo):
    shot = _shot(tmp_path, demo, max_time_step=1e-3, max_substeps=64)
    assert any("x 42 substep(s)" in line for line in check_shot(shot))


def test_check_prints_the_substeps_the_run_takes(tmp_path, demo):
    """Issue 16 (4): check printed ``substeps`` (1) where the run takes 5 (1/24 s over
    max_time_step 0.01 s)."""
    shot = _shot(tmp_path, demo, max_time_step=0.01)
    (line,) = [x for x in check_shot(shot) if "substep(s)" in x]
    assert line.endswith("x 5 substep(s)")


def test_solver_settings_refuse_a_bound_beyond_max_substeps():
    with pytest.raises(ValueError, match="max_substeps"):
        SolverSettings(time_step=1 / 24, max_time_step=1e-300)
    assert SolverSettings(time_step=1 / 24, max_time_step=1 / 240).frame_substeps == 10
