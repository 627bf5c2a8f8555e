"""The shot config's keys for the solver's numerics reach the solver, and bad values are
refused with the key named (exit code 2 through the command line)."""

import pytest

import secondary
from pipeline.shot import initial_state as startup
from pipeline.config.shot import CharacterConfig, MaterialConfig, shot_from_dict
from pipeline.errors import InputError
from pipeline.shot.simulate import solver_settings
from secondary.tolerances import DEFAULT_MAX_ITERATIONS, DEFAULT_RIG_CUT

BASE = {"input": "in.usd", "output": "out.usdc"}


def _settings(character=None, solver=None):
    data = BASE | {"defaults": character or {}} | ({"solver": solver} if solver else {})
    shot = shot_from_dict(data)
    return solver_settings(shot.defaults, shot, 1 / 24, MaterialConfig(model="arap",
                           density=1000.0), True, "rig")


def test_the_defaults_are_cheap_and_as_before():
    """Pass: backward Euler, no time-step bound, no preroll, at rest, rig cut at 1 body
    size, and Newton's own cap (200) when the config sets none."""
    s = _settings()
    assert (s.integrator, s.max_time_step, s.preroll, s.initial_velocity, s.rig_cut) == (
        "backward_euler", None, 0, "rest", DEFAULT_RIG_CUT)
    assert s.newton.max_iterations == DEFAULT_MAX_ITERATIONS
    assert s.frame_substeps == 1


def test_the_keys_reach_the_solver():
    s = _settings({"integrator": "bdf2", "max_time_step": 0.004, "preroll": 12,
                   "initial_velocity": "rig", "rig_cut": 3}, {"max_iterations": 40})
    assert (s.integrator, s.max_time_step, s.preroll, s.initial_velocity, s.rig_cut) == (
        "bdf2", 0.004, 12, "rig", 3.0)
    assert s.newton.max_iterations == 40 and s.frame_substeps == 11
    for off in (None, False):
        assert _settings({"rig_cut": off}).rig_cut is None
    d = s.as_dict()
    assert d["integrator"] == "bdf2" and d["preroll"] == 12 and d["rig_cut"] == 3.0


@pytest.mark.parametrize("key,value,says", [
    ("integrator", "verlet", "backward_euler, bdf2"), ("max_time_step", 0, "positive"),
    ("preroll", -1, "at least 0"), ("preroll", 2.5, "whole number"),
    ("initial_velocity", "fast", "rest, rig"), ("rig_cut", -1, "positive"),
    ("rig_cut", "big", "number")])
def test_bad_values_are_refused_naming_the_key(key, value, says):
    with pytest.raises(InputError, match=says) as err:
        shot_from_dict(BASE | {"defaults": {key: value}})
    assert f"defaults.{key}" in str(err.value)


def test_the_config_choices_are_the_solvers():
    assert CharacterConfig.INTEGRATORS == secondary.INTEGRATORS
    assert CharacterConfig.INITIAL_VELOCITIES == startup.INITIAL_VELOCITIES
