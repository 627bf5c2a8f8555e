
import pytest

from pipeline.config.shot import DEFAULT_MATERIAL, load_shot, shot_from_dict
from pipeline.errors import InputError


def _write(tmp_path, text, name="shot.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_relative_paths_resolve_against_the_yaml_file(tmp_path):
    sub = tmp_path / "shots"
    sub.mkdir()
    p = _write(sub, "input: ../caches/a.usd\noutput: out/a.usdc\nframes: [1, 24]\n")
    shot = load_shot(p)
    assert shot.input == (tmp_path / "caches" / "a.usd").resolve()
    assert shot.output == (sub / "out" / "a.usdc").resolve()
    assert shot.frames == (1.0, 24.0)
    assert not shot.is_reference_scene


def test_public_keys_and_defaults(tmp_path):
    p = _write(tmp_path, """
input: a.usd
output: o.usdc
characters:
  - prim: /Root/Body
    material: {model: arap, youngs_modulus: 1.0e5, poisson_ratio: 0.4, density: 1000}
    subspace: {modes: 16, clusters: 100}
  - prim: /Root/Tail
    material: {youngs_modulus: 2e4}       # PyYAML reads this as a string: accepted
    damping: 0.5
    gravity: true
""")
    shot = load_shot(p)
    body, tail = shot.characters
    assert body.material.youngs_modulus == 1.0e5 and body.subspace.modes == 16
    assert tail.material.over(DEFAULT_MATERIAL).youngs_modulus == 2e4
    assert tail.material.over(DEFAULT_MATERIAL).model == DEFAULT_MATERIAL.model
    assert tail.damping == (0.5, 0.0) and tail.gravity == "down"
    # defaults model only what a scene needs
    assert body.gravity is None and body.damping == (0.0, 0.0) and body.substeps == 1
    assert tail.subspace is None
    assert len(shot.digest()) == 64


@pytest.mark.parametrize("text, key, hint", [
    ("input: a.usd\noutptu: o.usdc\n", "outptu", "did you mean 'output'"),
    ("input: a.usd\noutput: o.usdc\ncharacters: [{prim: /A, materal: {}}]\n",
     "characters[0].materal", "did you mean 'material'"),
    ("input: a.usd\noutput: o.usdc\ncharacters: [{prim: /A, material: {model: arapp}}]\n",
     "characters[0].material.model", "arap"),
    ("input: a.usd\noutput: o.usdc\ncharacters: [{prim: /A, material: {poisson_ratio: 0.5}}]\n",
     "characters[0].material.poisson_ratio", "between"),
    ("input: a.usd\noutput: o.usdc\nframes: [10, 1]\n", "frames", "first <= last"),
    ("input: a.usd\n", "output", "missing"),
    ("input: a.usd\noutput: o.usdc\ncharacters: [{material: {}}]\n", "characters[0]", "prim"),
    ("input: a.usd\noutput: o.usdc\ndefaults: {substeps: 0}\n", "defaults.substeps", "at least 1"),
    ("input: a.usd\noutput: o.usdc\ndefaults: {handles: [{radius: 1}]}\n",
     "defaults.handles[0]", "position"),
    # second probe of issue 16: these were accepted, and the run never left frame 1
    ("input: a.usd\noutput: o.usdc\ndefaults: {substeps: 100000000000000000000}\n",
     "defaults.substeps", "at most 10000"),
    ("input: a.usd\noutput: o.usdc\ndefaults: {max_time_step: 1.0e-300, max_substeps: "
     "100000000000000000000000}\n", "defaults.max_substeps", "at most 10000"),
    ("input: a.usd\noutput: o.usdc\ncharacters: [{prim: /A, preroll: 1000000000000}]\n",
     "characters[0].preroll", "at most 10000"),
])
def test_bad_configs_name_the_file_and_key(tmp_path, text, key, hint):
    p = _write(tmp_path, text)
    with pytest.raises(InputError) as err:
        load_shot(p)
    msg = str(err.value)
    assert str(p) in msg and key in msg and hint in msg


def test_unreadable_configs(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_shot(tmp_path / "missing.yaml")
    p = _write(tmp_path, "input: [unclosed\n")
    with pytest.raises(InputError, match="not valid YAML"):
        load_shot(p)
    p = _write(tmp_path, "!!python/object/apply:os.system ['true']\n")
    with pytest.raises(InputError):  # safe_load only: configs are data
        load_shot(p)


def test_overrides_from_the_command_line(tmp_path):
    shot = shot_from_dict({"input": "a.json", "output": "o.usdc"}, tmp_path / "s.yaml")
    assert shot.is_reference_scene
    s2 = shot.with_overrides(frames=(2.0, 5.0), output=tmp_path / "x.usdc")
    assert s2.frames == (2.0, 5.0) and s2.output == tmp_path / "x.usdc"
    assert shot.frames is None
