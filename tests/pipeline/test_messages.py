"""Messages that read garbled or pointed nowhere (issue 16, defect 17), each as the user
sees it."""

from __future__ import annotations

from pathlib import Path

import pytest
from pxr import Usd, UsdGeom

from pipeline.config.shot import shot_from_dict
from pipeline.errors import InputError
from pipeline.output.report import CharacterReport
from pipeline.shot.check import check_shot
from tests.conftest import assert_refused, write_shot
from tests.pipeline.inputs import DEMO_PRIM, sphere_copy, write_demo

COARSE = {"sim_mesh": {"type": "voxel", "resolution": 4}}


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    return write_demo(tmp_path_factory.mktemp("demo") / "anim.usdc")


def test_the_inverted_elements_warning_reads(monkeypatch):
    rep = CharacterReport("/A")
    rep.inverted_elements, rep.flattened, rep.frame_numbers = [0, 3], [0, 0], [1.0, 2.0]
    (w,) = rep.summary_warnings()
    assert "strain is measured from:" not in w
    assert "det F <= 0, F measured from the rest shape, or from the rig's shape with " \
           "rest_shape: rig" in w


def test_no_skinned_mesh_names_the_config_keys_that_exist(tmp_path):
    from pipeline import usd

    path = tmp_path / "cube.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Mesh.Define(stage, "/Cube").CreatePointsAttr([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    stage.Save()
    with pytest.raises(InputError) as err:
        usd.read_characters(path)
    msg = str(err.value)
    assert "`prims`" not in msg
    assert "'characters'" in msg and "'prim'" in msg


@pytest.mark.parametrize("value, words", [(-1.0, "must be positive"),
                                          (0.7, "strictly between -1 and 0.5")])
def test_a_bound_with_one_side_reads(value, words):
    from pipeline.reference.scene import _json_number

    lo, hi = (0.0, None) if value < 0 else (-1.0, 0.5)
    with pytest.raises(InputError) as err:
        _json_number({"k": value}, "k", Path("scene.json"), lo=lo, hi=hi)
    assert words in str(err.value) and "None" not in str(err.value)


def test_a_config_bound_with_one_side_reads():
    with pytest.raises(InputError) as err:
        shot_from_dict({"input": "a.usd", "output": "o.usdc",
                        "defaults": {"material": {"poisson_ratio": 0.5}}}, "s.yaml")
    assert "strictly between -1 and 0.5, got 0.5" in str(err.value)


def test_check_says_in_its_first_line_whether_to_act(tmp_path, demo):
    shot = write_shot(tmp_path / "shot.yaml", input=demo, output=tmp_path / "o.usdc",
                      frames=[1, 3], defaults=COARSE)
    lines = check_shot(shot)
    assert lines[0] == f"config {shot}: ok, the run will start; review the 1 warning(s) below"
    i = next(i for i, x in enumerate(lines) if "warning:" in x)
    assert lines[i] == (f"{DEMO_PRIM}: warning: 6 of 36 constraint rows depend on the others "
                        "and were dropped")
    details = [x for x in lines[i + 1:] if x.startswith("    ")]
    assert len(details) >= 3 and all(len(x) <= 100 for x in details)
    assert any("finer sim_mesh.resolution" in x for x in details)
    good = write_shot(tmp_path / "good.yaml", input=demo, output=tmp_path / "o.usdc",
                      frames=[1, 3], defaults={"sim_mesh": {"resolution": 8}})
    first = check_shot(good)[0]
    assert first == f"config {good}: ok, nothing to act on"


def test_warning_lines_never_split_inside_parentheses():
    from pipeline.shot.check import warning_lines

    lines = warning_lines("/P: ", "head (a: b; c): one; two (x; y)")
    assert lines == ["/P: warning: head (a: b; c)", "    one", "    two (x; y)"]


def test_demo_names_every_file_it_writes_absolute(tmp_path, monkeypatch):
    import pipeline.preview.demo as demo_preview

    seen = {}
    monkeypatch.setattr(demo_preview, "render_preview",
                        lambda cache, out, against, **kw: seen.update(
                            cache=cache, out=out, against=against))
    monkeypatch.chdir(tmp_path)
    demo_preview.preview_demo(Path("out/demo"))
    assert all(Path(p).is_absolute() for p in seen.values())
    assert seen["out"] == tmp_path / "out" / "demo" / "demo_preview.mp4"


@pytest.mark.parametrize("scene", ["usd", "reference"])
def test_a_frames_range_from_the_command_line_is_blamed_on_it(tmp_path, capsys, demo,
                                                             scene, no_simulation):
    src = demo if scene == "usd" else sphere_copy(tmp_path / "scene", "sphere")
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=tmp_path / "o.usdc",
                      defaults=COARSE if scene == "usd" else None)
    err = assert_refused(capsys, ["run", shot, "--frames", "500:600", "-q"],
                         names=["--frames"])
    assert str(shot) not in err
    # the config's own frames are still the config's
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=tmp_path / "o.usdc",
                      frames=[500, 600], defaults=COARSE if scene == "usd" else None)
    assert_refused(capsys, ["check", shot], names=[f"{shot}: frames: "])
