"""How ``defaults`` and ``characters`` combine (docs/config.md): damping key by key, and a
volume density never read as an areal one."""

from __future__ import annotations

import pytest

from pipeline.config.shot import DEFAULT_AREAL_DENSITY, DEFAULT_MATERIAL, shot_from_dict


def _shot(defaults=None, character=None):
    data = {"input": "in.usd", "output": "out.usdc",
            "characters": [{"prim": "/Root/Body", **(character or {})}]}
    if defaults is not None:
        data["defaults"] = defaults
    return shot_from_dict(data)


@pytest.mark.parametrize("defaults,character,want", [
    ({"damping": {"mass": 1.0, "stiffness": 0.1}}, {"damping": {"stiffness": 0.2}}, (1.0, 0.2)),
    ({"damping": {"mass": 1.0, "stiffness": 0.1}}, {"damping": {"mass": 3.0}}, (3.0, 0.1)),
    ({"damping": {"mass": 1.0, "stiffness": 0.1}}, {"damping": 2.0}, (2.0, 0.1)),
    ({"damping": {"mass": 1.0, "stiffness": 0.1}}, {}, (1.0, 0.1)),
    ({"damping": 0.5}, {"damping": {"stiffness": 0.2}}, (0.5, 0.2)),
    (None, {"damping": {"stiffness": 0.2}}, (0.0, 0.2)),
])
def test_damping_merges_key_by_key(defaults, character, want):
    (c,) = _shot(defaults, character).characters
    assert c.damping == want


def _density(defaults, character):
    (c,) = _shot(defaults, character).characters
    return c.material.over(DEFAULT_MATERIAL).density


def test_a_mass_spring_character_does_not_inherit_a_volume_density():
    defaults = {"material": {"model": "arap", "density": 1000}}
    assert _density(defaults, {"material": {"model": "mass_spring"}}) == DEFAULT_AREAL_DENSITY
    # the defaults' density without a model is a tet model's (DEFAULT_MATERIAL's) too
    assert _density({"material": {"density": 1100}},
                    {"material": {"model": "mass_spring"}}) == DEFAULT_AREAL_DENSITY
    # its own areal density, and an areal default, are kept
    assert _density(defaults, {"material": {"model": "mass_spring", "density": 0.5}}) == 0.5
    assert _density({"material": {"model": "mass_spring", "density": 0.4}}, {}) == 0.4
    assert _density({"material": {"model": "mass_spring", "density": 0.4}},
                    {"material": {"stretch_stiffness": 50}}) == 0.4


def test_a_tet_character_does_not_inherit_an_areal_density():
    defaults = {"material": {"model": "mass_spring", "density": 0.3}}
    assert _density(defaults, {"material": {"model": "arap"}}) == DEFAULT_MATERIAL.density
    assert _density({"material": {"density": 900}}, {"material": {"model": "neohookean"}}) == 900
