"""A character's subspace settings are validated as a whole and every problem is named
with the config file (issue 16, defect 13: ``error: /Root/Body: subspace: ...`` named no
file, and incompatible settings came one per run)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.config.shot import shot_from_dict
from pipeline.errors import InputError
from tests.conftest import assert_refused
from tests.pipeline.inputs import DEMO_PRIM, coarse_demo_shot, write_demo

@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    return write_demo(tmp_path_factory.mktemp("demo") / "anim.usdc")


_shot = coarse_demo_shot


@pytest.mark.parametrize("command", ["run", "check"])
def test_every_subspace_problem_is_named_at_once_with_the_file(tmp_path, capsys, demo,
                                                               command):
    shot = _shot(tmp_path, demo, material={"model": "neohookean"}, integrator="bdf2",
                 initial_velocity="rig",
                 subspace={"type": "skinning_eigenmodes", "modes": 500,
                           "method": "local_global"})
    argv = [command, shot] + (["-q"] if command == "run" else [])
    err = assert_refused(capsys, argv, names=[
        f"{shot}: {DEMO_PRIM}: 4 problems", "initial_velocity", "integrator",
        "subspace.method", "subspace.modes"], absent=[tmp_path / "out"])
    assert err.count("\n  - ") == 4


@pytest.mark.parametrize("command", ["run", "check"])
def test_one_subspace_problem_names_the_file_and_key(tmp_path, capsys, demo, command):
    shot = _shot(tmp_path, demo, initial_velocity="rig", subspace={"modes": 4})
    argv = [command, shot] + (["-q"] if command == "run" else [])
    assert_refused(capsys, argv, names=[f"{shot}: {DEMO_PRIM}: initial_velocity: ",
                                        "preroll"], absent=[tmp_path / "out"])


@pytest.mark.parametrize("command", ["run", "check"])
def test_a_subspace_that_cannot_be_built_names_the_file(tmp_path, capsys, demo, command):
    """More modes than the rig's constraint leaves (but fewer than the vertices): only
    building the subspace tells, and its message names the file too."""
    shot = _shot(tmp_path, demo, subspace={"modes": 90, "clusters": 10})
    argv = [command, shot] + (["-q"] if command == "run" else [])
    assert_refused(capsys, argv, names=[f"{shot}: {DEMO_PRIM}: subspace: ", "modes"],
                   absent=[tmp_path / "out"])


def test_every_problem_of_a_subspace_mapping_is_named_at_once():
    data = {"input": "a.usd", "output": "o.usdc",
            "defaults": {"subspace": {"type": "linear_modes", "clusters": 4,
                                      "method": "local_global", "tolerance": -1}}}
    with pytest.raises(InputError) as err:
        shot_from_dict(data, "shot.yaml")
    msg = str(err.value)
    assert msg.startswith("shot.yaml: 3 problems:")
    for key in ("defaults.subspace.clusters", "defaults.subspace.method",
                "defaults.subspace.tolerance"):
        assert f"  - {key}: " in msg
