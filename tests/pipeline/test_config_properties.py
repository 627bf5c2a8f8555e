"""Property-based tests of the shot-config loader (hypothesis): whatever the data, loading
it gives a ShotConfig or an InputError with a message that names the file or key, never a
traceback; and a loaded config's digest, materials and solver settings never fail either.
"""

from __future__ import annotations

import math

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.config import (DEFAULT_MATERIAL, CharacterConfig, MaterialConfig, ShotConfig,
                             SimMeshConfig, SolverConfig, SubspaceConfig, load_shot,
                             shot_from_dict)
from pipeline.errors import InputError
from pipeline.simulate import make_material, solver_settings

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

#: values of any kind a YAML file can hold (finite or not)
scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10 ** 6, 10 ** 6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.sampled_from(["1e5", "arap", "voxel", "skel", "rig", "bdf2", "/Root/Body", "auto"]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=12)


def _mapping(keys):
    """Mappings of some of ``keys`` (and a stray one now and then) to any values."""
    return st.dictionaries(st.one_of(st.sampled_from(list(keys)), st.text(max_size=6)),
                           values, max_size=len(keys) // 2 + 2)


def _character_values():
    sub = {"material": _mapping(MaterialConfig.KEYS), "sim_mesh": _mapping(SimMeshConfig.KEYS),
           "subspace": _mapping(SubspaceConfig.KEYS),
           "damping": st.one_of(values, _mapping(("mass", "stiffness"))),
           "handles": st.lists(_mapping(("position", "radius", "vertices")), max_size=3)}
    return st.dictionaries(st.sampled_from(list(CharacterConfig.KEYS)),
                           st.one_of(values, *sub.values()), max_size=6).flatmap(
        lambda d: st.fixed_dictionaries({k: sub[k] if k in sub else st.just(v)
                                         for k, v in d.items()}))


shots = st.fixed_dictionaries(
    {"input": st.sampled_from(["in.usd", "scene.json", "", 3, None]),
     "output": st.sampled_from(["out.usdc", "out.usda", "o.abc", None, 1.5])},
    optional={"frames": st.one_of(values, st.lists(st.floats(), max_size=3)),
              "characters": st.one_of(values, st.lists(_character_values(), max_size=3)),
              "defaults": st.one_of(values, _character_values()),
              "solver": st.one_of(values, _mapping(SolverConfig.KEYS)),
              "flatten": values, "name": values, "extra": values})


def _use(shot: ShotConfig) -> None:
    """What the runners do with a config before any file is read."""
    assert isinstance(shot.digest(), str)
    for c in (shot.characters or (shot.defaults,)):
        m = c.material.over(DEFAULT_MATERIAL)
        try:
            make_material(m)
        except InputError:
            pass
        solver_settings(c, shot, 1.0 / 24.0, m, True, c.rest_shape or "rig")


def _message_ok(err: InputError) -> None:
    text = str(err)
    assert text and len(text) < 2000, text
    assert err.path or err.key, f"the message names no file or key: {text}"


@SETTINGS
@given(shots)
def test_the_loader_gives_a_config_or_an_input_error(data):
    try:
        shot = shot_from_dict(data, "shot.yaml")
    except InputError as err:
        _message_ok(err)
        return
    _use(shot)


@SETTINGS
@given(_character_values(), _character_values())
def test_defaults_and_characters_combine_without_a_traceback(defaults, character):
    data = {"input": "in.usd", "output": "out.usdc", "defaults": defaults,
            "characters": [dict(character, prim="/Root/Body")]}
    try:
        shot = shot_from_dict(data, "shot.yaml")
    except InputError as err:
        _message_ok(err)
        return
    (c,) = shot.characters
    for key in ("substeps", "max_substeps", "preroll"):
        assert isinstance(getattr(c, key), int)
    assert all(isinstance(x, float) and math.isfinite(x) and x >= 0 for x in c.damping)
    _use(shot)


@settings(max_examples=100, deadline=None)
@given(st.text(alphabet=st.sampled_from(list("ab:-[]{}&*!|>'\"#\n ,.0123456789e")),
               max_size=80))
def test_any_text_is_a_config_or_an_input_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("yaml") / "shot.yaml"
    path.write_text(text)
    try:
        shot = load_shot(path)
    except InputError as err:
        assert str(path) in str(err)
        return
    _use(shot)


@SETTINGS
@given(values)
def test_a_config_round_trips_through_yaml_or_is_refused(tmp_path_factory, extra):
    """A config written by yaml.safe_dump loads as the same data does."""
    data = {"input": "in.usd", "output": "out.usdc", "defaults": {"material": extra}}
    path = tmp_path_factory.mktemp("yaml") / "shot.yaml"
    try:
        path.write_text(yaml.safe_dump(data))
    except yaml.YAMLError:
        return
    outcomes = []
    for load in (lambda: load_shot(path), lambda: shot_from_dict(yaml.safe_load(
            path.read_text()), path)):
        try:
            outcomes.append(load().defaults)
        except InputError as err:
            outcomes.append(str(err))
    assert outcomes[0] == outcomes[1]
