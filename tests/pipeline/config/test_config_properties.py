"""Property-based tests of the shot-config loader (hypothesis): whatever the data, loading
it gives a ShotConfig or an InputError with a message that names the file or key, never a
traceback; and a loaded config's digest, materials and solver settings never fail either.
"""

from __future__ import annotations

import json
import math

import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from pipeline.config.shot import (DEFAULT_MATERIAL, LINEAR_SOLVERS, TET_MODELS, CharacterConfig,
                             MaterialConfig, ShotConfig, SimMeshConfig, SolverConfig,
                             SubspaceConfig, load_shot, shot_from_dict)
from pipeline.errors import InputError
from pipeline.physics.material import make_material
from pipeline.shot.simulate import solver_settings

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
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


# ------------------------------------------------------------------ valid configs
# Drawn from the documented ranges (docs/config.md), so that the loader must accept them;
# `_one_key_changed` then gives one key any value, which it must accept or refuse by name.

positive = st.floats(1e-3, 1e6)
tet_material = st.fixed_dictionaries(
    {"model": st.sampled_from(TET_MODELS)},
    optional={"poisson_ratio": st.floats(-0.9, 0.49), "density": st.floats(1.0, 1e4),
              "damping_ratio": st.floats(0.0, 2.0)}).flatmap(
    lambda m: st.one_of(st.just(m), st.floats(1e2, 1e8).map(lambda e: m | {"youngs_modulus": e}),
                        st.floats(0.1, 20.0).map(lambda f: m | {"jiggle": f})))
spring_material = st.fixed_dictionaries(
    {"model": st.just("mass_spring")},
    optional={"density": positive, "stretch_stiffness": positive,
              "bending_stiffness": st.floats(0.0, 1e3)})
sim_mesh = st.one_of(
    st.fixed_dictionaries({"type": st.just("voxel")}, optional={"resolution": st.integers(1, 40)}),
    st.just({"type": "file", "path": "tets.mesh"}),
    st.just({"type": "prim", "prim": "/Root/Tets"}),
    st.just({"type": "tetrahedralize"}))
subspace = st.one_of(
    st.fixed_dictionaries({"type": st.just("skinning_eigenmodes")},
                          optional={"modes": st.integers(1, 64), "clusters": st.integers(1, 200),
                                    "method": st.sampled_from(["local_global", "newton"])}),
    st.fixed_dictionaries({"type": st.just("linear_modes")},
                          optional={"modes": st.integers(1, 64), "method": st.just("newton")}),
    st.fixed_dictionaries({"error": st.floats(1e-4, 0.5)},
                          optional={"calibration_frames": st.integers(2, 60),
                                    "tolerance": positive, "iterations": st.integers(1, 20)}))
vector = st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3)
region = st.one_of(
    st.fixed_dictionaries({"joints": st.just(["Root/Spine"]),
                           "material": st.just({"youngs_modulus": 2e4})}),
    st.fixed_dictionaries({"primvar": st.just("region"), "value": st.integers(0, 5),
                           "material": st.just({"jiggle": 3.0, "poisson_ratio": 0.3})}))
character_options = {
    "enabled": st.booleans(), "rig": st.sampled_from(["skel", "handles"]),
    "handles": st.lists(st.fixed_dictionaries({"position": vector}, optional={"radius": positive}),
                        min_size=1, max_size=3),
    "sim_mesh": sim_mesh, "gravity": st.one_of(st.booleans(), st.none(), vector),
    "momentum_leaking": st.booleans(), "rest_shape": st.sampled_from(["rig", "rest"]),
    "subspace": subspace, "integrator": st.sampled_from(CharacterConfig.INTEGRATORS),
    "max_time_step": positive, "preroll": st.integers(0, 10),
    "initial_velocity": st.sampled_from(CharacterConfig.INITIAL_VELOCITIES),
    "rig_cut": st.one_of(st.none(), positive), "stiffness_map": st.sampled_from(
        ["secondary:stiffness", "primvars:paint", None]), "regions": st.lists(region, max_size=2)}


def _valid_character(prim: str | None):
    def finish(c):
        c = dict(c)
        if "damping_ratio" not in c.get("material", {}):
            return st.one_of(st.just(c), st.floats(0.0, 10.0).map(lambda d: c | {"damping": d}),
                             st.fixed_dictionaries({}, optional={"mass": st.floats(0.0, 10.0),
                                                                 "stiffness": st.floats(0.0, 0.1)})
                             .map(lambda d: c | {"damping": d}))
        return st.just(c)

    required = {"material": st.one_of(tet_material, spring_material)}
    if prim is not None:
        required["prim"] = st.just(prim)
    substeps = st.integers(1, 4).flatmap(lambda n: st.fixed_dictionaries(
        {"substeps": st.just(n)}, optional={"max_substeps": st.integers(n, 32)}))
    return st.tuples(st.fixed_dictionaries(required, optional=character_options), substeps).map(
        lambda cs: cs[0] | cs[1]).flatmap(finish)


valid_shots = st.fixed_dictionaries(
    {"input": st.just("in.usd"), "output": st.sampled_from(["out.usdc", "out.usda"])},
    optional={"frames": st.tuples(st.integers(-10, 100), st.integers(0, 50)).map(
                  lambda ab: [ab[0], ab[0] + ab[1]]),
              "characters": st.lists(st.sampled_from(["/Root/Body", "/Root/Ears"]).flatmap(
                  _valid_character), min_size=1, max_size=2),
              "defaults": _valid_character(None),
              "solver": st.fixed_dictionaries({}, optional={
                  "tolerance": st.floats(1e-9, 1e-2), "max_iterations": st.integers(1, 100),
                  "linear_solver": st.sampled_from(LINEAR_SOLVERS),
                  "reuse_factorization": st.booleans()}),
              "flatten": st.booleans(), "name": st.text(min_size=1, max_size=8)})


def _key_paths(data, where=""):
    """(dotted key path as InputError names it, container, key) of every key in `data`."""
    for k, v in data.items():
        here = f"{where}.{k}" if where else k
        yield here, data, k
        if isinstance(v, dict):
            yield from _key_paths(v, here)
        elif isinstance(v, list):
            for i, x in enumerate(v):
                if isinstance(x, dict):
                    yield from _key_paths(x, f"{here}[{i}]")


def _one_key_changed(data):
    """`data` with one of its keys (or a stray new one) given any value: (data, key path)."""
    paths = [p for p, _, _ in _key_paths(data)]

    def change(choice):
        (path, stray), value = choice
        # a copy with no shared mappings (deepcopy keeps a mapping that the strategy
        # drew once for two places shared, so a change would land in both)
        out = json.loads(json.dumps(data))
        for p, container, k in _key_paths(out):
            if p == path:
                if stray:
                    k = "stray_key"
                    p = p.rsplit(".", 1)[0] + ".stray_key" if "." in p else k
                container[k] = value
                return out, p
        raise AssertionError(path)

    return st.tuples(st.tuples(st.sampled_from(paths), st.booleans()), values).map(change)


def _parent(key: str) -> str:
    return key.rsplit(".", 1)[0] if "." in key else ""


def _use(shot: ShotConfig) -> None:
    """What the runners do with a config before any file is read."""
    assert isinstance(shot.digest(), str)
    for c in (shot.characters or (shot.defaults,)):
        m = c.material.over(DEFAULT_MATERIAL)
        try:
            make_material(m)
        except InputError as err:
            # only a dial leaves no modulus (the runner derives it from the body): the
            # refusal names the missing key
            assert m.jiggle is not None and m.youngs_modulus is None, err
            _message_ok(err)
            assert "youngs_modulus" in str(err), err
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


@settings(max_examples=100, deadline=None, derandomize=True)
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


@SETTINGS
@given(valid_shots)
def test_a_valid_config_loads_and_is_usable(data):
    """Every config drawn from the documented ranges is accepted (no InputError)."""
    event(f"{len(data.get('characters', ()))} character(s)")
    _use(shot_from_dict(data, "shot.yaml"))


@SETTINGS
@given(valid_shots.flatmap(_one_key_changed))
def test_a_valid_config_with_one_key_changed_loads_or_names_that_key(changed):
    """One key of a valid config given any value: accepted, or refused by a message at
    that key (under it, or at a sibling key whose rule it breaks)."""
    data, key = changed
    try:
        shot = shot_from_dict(data, "shot.yaml")
    except InputError as err:
        event("refused")
        _message_ok(err)
        assert err.key and (err.key == key or err.key.startswith((key + ".", key + "["))
                            or _parent(err.key) == _parent(key)), (key, str(err))
        return
    event("accepted")
    _use(shot)
