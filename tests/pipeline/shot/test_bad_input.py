"""Bad input refused before simulating (issue 8): each case is a test of the exit code, of
the message (the file, the key or the prim), of the absence of output, and of an input
left untouched (sha256 before and after); ``secondary check`` refuses what ``run``
refuses.

The inputs are small: the demo character (tests/pipeline/inputs.py) with a sim mesh of a
few cells, and the sphere reference scene.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.output.report import report_path
from tests.conftest import assert_refused, write_shot
from tests.pipeline.inputs import (COARSE, DEMO_PRIM, coincident_points, opening_stage,
                                   sphere_copy, with_time_codes_per_second, write_demo,
                                   zero_weights)


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    """The demo cache, shared (read-only: every test checks that it stays as it was)."""
    return write_demo(tmp_path_factory.mktemp("demo") / "anim.usdc")


def _shot(tmp_path, input, output=None, **data) -> Path:
    data.setdefault("frames", [1, 3])
    data.setdefault("defaults", COARSE)
    return write_shot(tmp_path / "shot.yaml", input=input,
                      output=output or tmp_path / "out" / "o.usdc", **data)


COMMANDS = ["run", "check"]


def _argv(command, shot):
    return [command, shot, "-q"] if command == "run" else [command, shot]


# ------------------------------------------------------------------------- outputs


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("kind", ["sublayer", "reference", "payload", "clip"])
def test_an_output_that_is_a_layer_of_the_input_is_refused(tmp_path, capsys, demo, kind,
                                                           command, no_simulation):
    anim = tmp_path / "anim.usdc"
    anim.write_bytes(demo.read_bytes())
    stage, layer = opening_stage(kind, tmp_path, anim)
    shot = _shot(tmp_path, stage, output=layer)
    assert_refused(capsys, _argv(command, shot), names=[str(layer), "layer", "input"],
                   inputs=[stage, anim, layer], absent=[report_path(layer), tmp_path / "out"])


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("where", ["output", "report", "reference scene output"])
def test_an_output_or_report_that_is_a_folder_is_refused_before_simulating(
        tmp_path, capsys, demo, where, command, no_simulation):
    out = tmp_path / "out" / "o.usdc"
    folder = report_path(out) if where == "report" else out
    folder.mkdir(parents=True)
    (folder / "keep.txt").write_text("a file of the user's")
    src = demo
    if where == "reference scene output":
        src = sphere_copy(tmp_path / "scene", "sphere")
    shot = _shot(tmp_path, src, output=out, frames=[1, 2])
    assert_refused(capsys, _argv(command, shot), names=[str(out), "folder"],
                   inputs=[src, folder / "keep.txt"], absent=[tmp_path / "out", folder])


@pytest.mark.parametrize("command", COMMANDS)
def test_an_output_under_a_file_is_refused(tmp_path, capsys, demo, command, no_simulation):
    (tmp_path / "out").write_text("not a folder")
    shot = _shot(tmp_path, demo, output=tmp_path / "out" / "o.usdc")
    assert_refused(capsys, _argv(command, shot), names=["out", "is a file"],
                   inputs=[demo, tmp_path / "out"])


# ------------------------------------------------------------------------- the config


def test_a_huge_voxel_resolution_is_refused_at_once_with_its_estimate(tmp_path, capsys, demo,
                                                                      no_simulation):
    import tracemalloc

    shot = _shot(tmp_path, demo, defaults={"sim_mesh": {"resolution": 10000}})
    tracemalloc.start()
    try:
        err = assert_refused(capsys, ["run", shot, "-q"],
                             names=["shot.yaml", DEMO_PRIM, "sim_mesh.resolution", "tets",
                                    "GiB", "resolution of at most"],
                             inputs=[demo], absent=[tmp_path / "out"])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # refused from the estimate: nothing of the size of a 10000^3 lattice was allocated
    assert peak < 200 * 2**20, f"{peak / 2**20:.0f} MiB allocated before the refusal"
    assert "10000 x" in err
    # a resolution whose lattice is voxelised but whose mesh is too large: counted exactly
    shot = _shot(tmp_path, demo, defaults={"sim_mesh": {"resolution": 110}})
    err = assert_refused(capsys, ["check", shot], names=["sim_mesh.resolution", "tets"],
                         inputs=[demo])
    assert "about" not in err.split("tets")[0], "an exact count is not an estimate"


def _alias_bomb(levels: int = 12) -> str:
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines)


@pytest.mark.parametrize("case", ["bomb", "bomb in a value", "recursive", "deep"])
def test_yaml_alias_bombs_and_recursion_are_refused_with_a_short_message(tmp_path, capsys,
                                                                         demo, case):
    shot = tmp_path / "shot.yaml"
    head = f"input: {demo}\noutput: {tmp_path / 'out' / 'o.usdc'}\n"
    if case == "bomb":
        text = head + _alias_bomb()
    elif case == "bomb in a value":  # the expansion under a key the loader reads
        text = head + _alias_bomb() + "\nframes: *a11\n"
    elif case == "recursive":
        text = head + "defaults: &d {material: *d}\n"
    else:
        text = head + "defaults: " + "[" * 200 + "]" * 200 + "\n"
    shot.write_text(text)
    for command in COMMANDS:
        err = assert_refused(capsys, _argv(command, shot), names=["shot.yaml"],
                             inputs=[demo, shot], absent=[tmp_path / "out"])
        assert len(err) < 600, f"the message echoes the expansion: {len(err)} characters"
        assert "lol" not in err


@pytest.mark.parametrize("key,data", [
    ("defaults.substeps", {"defaults": {"substeps": None}}),
    ("defaults.max_substeps", {"defaults": {"max_substeps": None}}),
    ("defaults.material.youngs_modulus", {"defaults": {"material": {"youngs_modulus": None}}}),
    ("characters[0].damping", {"characters": [{"prim": DEMO_PRIM, "damping": None}]}),
    ("defaults.sim_mesh", {"defaults": {"sim_mesh": None}}),
    ("solver.tolerance", {"solver": {"tolerance": None}}),
    ("solver", {"solver": None}),
    ("name", {"name": None}),
])
def test_null_where_it_means_nothing_is_refused_naming_the_key(tmp_path, capsys, demo, key,
                                                               data):
    import yaml

    shot = tmp_path / "shot.yaml"  # (write_shot leaves top-level nulls out)
    shot.write_text(yaml.safe_dump({"input": str(demo), "output": str(tmp_path / "out" / "o.usdc"),
                                    "frames": [1, 3]} | data))
    text = shot.read_text()
    for command in COMMANDS:
        assert_refused(capsys, _argv(command, shot), names=["shot.yaml", f"{key}: null"],
                       inputs=[demo, shot], absent=[tmp_path / "out"])
    assert shot.read_text() == text


def test_null_where_it_has_a_meaning_is_accepted(tmp_path, capsys, demo):
    shot = tmp_path / "shot.yaml"
    shot.write_text(f"input: {demo}\noutput: {tmp_path / 'o.usdc'}\nframes: null\n"
                    "defaults:\n  gravity: null\n  rig_cut: null\n  max_time_step: null\n"
                    "  sim_mesh: {resolution: 4}\n")
    assert main(["check", str(shot)]) == 0, capsys.readouterr().err
    assert "48 frames" in capsys.readouterr().out  # frames: null is the stage's range


@pytest.mark.parametrize("frames", [[float("nan"), 3], [1, float("inf")]])
def test_non_finite_frames_in_the_config_are_refused(tmp_path, capsys, demo, frames):
    shot = _shot(tmp_path, demo, frames=frames)
    for command in COMMANDS:
        assert_refused(capsys, _argv(command, shot), names=["shot.yaml", "frames", "finite"],
                       inputs=[demo], absent=[tmp_path / "out"])


@pytest.mark.parametrize("text", ["nan:3", "1:inf"])
def test_non_finite_frames_on_the_command_line_are_a_usage_error(tmp_path, capsys, demo, text):
    shot = _shot(tmp_path, demo)
    with pytest.raises(SystemExit) as e:
        main(["run", str(shot), "--frames", text, "-q"])
    assert e.value.code == 2 and "finite" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------- the stage


@pytest.mark.parametrize("tcps", [0.0, -24.0])
def test_a_zero_or_negative_time_codes_per_second_is_refused(tmp_path, capsys, demo, tcps):
    src = with_time_codes_per_second(demo, tmp_path / "tcps.usdc", tcps)
    shot = _shot(tmp_path, src)
    for command in COMMANDS:
        assert_refused(capsys, _argv(command, shot), names=[str(src), "timeCodesPerSecond"],
                       inputs=[src], absent=[tmp_path / "out"])


@pytest.mark.parametrize("case", ["zero weights", "coincident points"])
def test_a_mesh_with_nothing_to_simulate_is_refused_naming_the_file_and_prim(tmp_path, capsys,
                                                                            case):
    over = zero_weights() if case == "zero weights" else coincident_points()
    src = write_demo(tmp_path / "bad.usdc", **over)
    shot = _shot(tmp_path, src)
    word = "weights" if case == "zero weights" else "coincide"
    for command in COMMANDS:
        assert_refused(capsys, _argv(command, shot), names=[str(src), DEMO_PRIM, word],
                       inputs=[src], absent=[tmp_path / "out"])


@pytest.mark.parametrize("prim", ["/Demo/blobb", "/Demo/Skeleton", "not/absolute"])
def test_a_wrong_prim_lists_the_skinned_meshes_of_the_stage(tmp_path, capsys, demo, prim):
    shot = _shot(tmp_path, demo, characters=[{"prim": prim}])
    for command in COMMANDS:
        assert_refused(capsys, _argv(command, shot),
                       names=[str(demo), prim, "skinned meshes: /Demo/blob"],
                       inputs=[demo], absent=[tmp_path / "out"])


def test_an_unreadable_input_says_why(tmp_path, capsys, demo, monkeypatch):
    src = tmp_path / "locked.usdc"
    src.write_bytes(demo.read_bytes())
    real_open = os.open

    def denied(path, *args, **kwargs):  # as the OS answers a file without read permission
        if Path(path) == src:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", denied)
    shot = _shot(tmp_path, src)
    for command in COMMANDS:
        assert_refused(capsys, _argv(command, shot), names=[str(src), "Permission denied"],
                       inputs=[src], absent=[tmp_path / "out"])


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files without read permission")
def test_an_unreadable_input_says_why_for_real(tmp_path, capsys, demo):
    src = tmp_path / "locked.usdc"
    src.write_bytes(demo.read_bytes())
    src.chmod(0)
    shot = _shot(tmp_path, src)
    assert_refused(capsys, ["check", shot], names=[str(src), "Permission denied"])


# ------------------------------------------------------------------------- materials


@pytest.mark.parametrize("material,word,fix", [
    ({"youngs_modulus": 1e300}, "too stiff", "a youngs_modulus near"),
    ({"density": 1e-300}, "too stiff", "a density near"),
    ({"density": 1e300}, "too soft", "a density near"),
    ({"youngs_modulus": 1e-30}, "too soft", "a youngs_modulus near")])
def test_absurd_materials_are_refused_with_the_dimensionless_stiffness(tmp_path, capsys, demo,
                                                                       material, word, fix):
    shot = _shot(tmp_path, demo, characters=[{"prim": DEMO_PRIM, "material": material}])
    for command in COMMANDS:
        assert_refused(capsys, _argv(command, shot),
                       names=["shot.yaml", f"{DEMO_PRIM}: material", word, "dt^2", fix],
                       inputs=[demo], absent=[tmp_path / "out"])


def test_the_material_range_scales_with_the_body(tmp_path, capsys):
    """A 1 mm demo (metersPerUnit 1/430 of the 0.43 m demo) is fine with E = 0.1 Pa, and
    a material that suits the 0.43 m body is refused at 1 mm only where it is absurd."""
    small = write_demo(tmp_path / "small.usdc", meters_per_unit=1e-3 / 0.43)
    for E, ok in ((0.1, True), (1e5, True), (1e16, False)):
        shot = _shot(tmp_path, small, defaults=COARSE | {"material": {"youngs_modulus": E}})
        rc = main(["check", str(shot)])
        err = capsys.readouterr().err
        assert (rc == 0) == ok, (E, err)


# ------------------------------------------------------------------------- reference scenes


def test_an_unknown_model_in_a_reference_scene_names_the_file_and_key(tmp_path, capsys):
    scene = sphere_copy(tmp_path / "scene", "sphere")
    data = json.loads(scene.read_text())
    data["model"] = "plasticine"
    scene.write_text(json.dumps(data))
    shot = _shot(tmp_path, scene, frames=[0, 2], defaults={})
    for command in COMMANDS:
        assert_refused(capsys, _argv(command, shot),
                       names=[str(scene), "model", "plasticine", "arap"],
                       inputs=[scene], absent=[tmp_path / "out"])
    # the config's own model wins over the scene's, and then the scene runs
    shot = _shot(tmp_path, scene, frames=[0, 2], defaults={"material": {"model": "arap"}})
    assert main(["check", str(shot)]) == 0, capsys.readouterr().err


def test_a_mass_spring_reference_scene_is_refused(tmp_path, capsys):
    scene = sphere_copy(tmp_path / "scene", "sphere")
    shot = _shot(tmp_path, scene, frames=[0, 2],
                 defaults={"material": {"model": "mass_spring"}})
    assert_refused(capsys, ["check", shot], names=["shot.yaml", "material.model"],
                   inputs=[scene])
