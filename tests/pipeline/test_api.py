"""The in-process API (pipeline.api, docs/api.md) on stages built in memory.

The check that matters: the layer `augment` returns, applied over the in-memory stage,
composes the same points, bit for bit, as `secondary run` writes for the same stage
saved to disk (one core, :func:`pipeline.shot.usd_shot.simulate_usd_stage`, behind both).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from pxr import Sdf, Usd, UsdGeom

from pipeline import Cancelled, augment, usd
from pipeline.api import augment_with_report
from pipeline.cli import main
from pipeline.demo.shot import build_demo_cache
from pipeline.errors import InputError
from pipeline.output.report import report_path
from tests.conftest import REPO

#: the demo's mesh, simulated over a stretch of its hop where the ears swing
FRAMES = [10, 16]
SIM_MESH = {"type": "voxel", "resolution": 5}


def _config(prim: str, **extra) -> dict:
    return {"frames": list(FRAMES), "characters": [{"prim": prim, "sim_mesh": SIM_MESH} | extra]}


def _in_memory(path: Path) -> Usd.Stage:
    """A stage with no file: the content of ``path`` copied into an in-memory root layer."""
    src = Usd.Stage.Open(str(path))
    stage = Usd.Stage.CreateInMemory("api_test.usda")
    stage.GetRootLayer().TransferContent(src.GetRootLayer())
    return stage


def _points(stage: Usd.Stage, prim: str, frames) -> list:
    attr = UsdGeom.Mesh(stage.GetPrimAtPath(prim)).GetPointsAttr()
    return [np.asarray(attr.Get(float(t))) for t in frames]


def _snapshot(stage: Usd.Stage) -> tuple:
    """Everything a caller would notice changing: each layer's text, the stack, the
    edit target."""
    return ([layer.identifier for layer in stage.GetLayerStack()],
            stage.GetRootLayer().ExportToString(), stage.GetSessionLayer().ExportToString(),
            stage.GetEditTarget().GetLayer().identifier)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """(in-memory stage, mesh prim, the stage saved to disk, the stage's all frames)."""
    d = tmp_path_factory.mktemp("api_demo")
    prim = build_demo_cache(d / "anim.usdc")
    stage = _in_memory(d / "anim.usdc")
    disk = d / "exported.usdc"
    assert stage.GetRootLayer().Export(str(disk))
    frames = usd.read_characters(stage, prims=[prim])[0][0].frames
    return stage, prim, disk, frames


@pytest.fixture(scope="module")
def augmented(demo):
    stage, prim, _, _ = demo
    before = _snapshot(stage)
    layer, report = augment_with_report(stage, _config(prim))
    return layer, report, (before, _snapshot(stage))


@pytest.fixture(scope="module")
def cli_points(demo, tmp_path_factory):
    """What ``secondary run`` composes for the same stage, saved to disk."""
    _, prim, disk, frames = demo
    d = tmp_path_factory.mktemp("api_cli")
    shot = d / "shot.yaml"
    shot.write_text(yaml.safe_dump(_config(prim) | {"input": str(disk),
                                                    "output": str(d / "out.usdc")}))
    assert main(["run", str(shot), "-q"]) == 0
    return _points(Usd.Stage.Open(str(d / "out.usdc")), prim, frames)


def test_the_layer_holds_only_over_specs_and_no_sublayer(augmented, demo):
    layer, report, _ = augmented
    assert layer.anonymous and list(layer.subLayerPaths) == []
    specs = []
    layer.Traverse(Sdf.Path.absoluteRootPath,
                   lambda p: specs.append(layer.GetPrimAtPath(p)) if p.IsPrimPath() else None)
    assert specs and all(s.specifier == Sdf.SpecifierOver for s in specs)
    data = dict(layer.customLayerData)
    assert data["secondary:input"] == demo[0].GetRootLayer().identifier
    assert len(data["secondary:config_sha256"]) == 64 and "secondary:version" in data
    assert report["output"] is None and report["input"] == data["secondary:input"]
    assert [c["prim"] for c in report["characters"]] == [demo[1]]


def test_applied_in_the_session_it_composes_what_secondary_run_writes_bit_for_bit(
        demo, augmented, cli_points):
    stage, prim, _, frames = demo
    layer = augmented[0]
    rig_only = _points(stage, prim, frames)
    usd.apply_in_session(stage, layer)
    try:
        assert stage.GetSessionLayer().subLayerPaths[0] == layer.identifier
        got = _points(stage, prim, frames)
    finally:
        stage.GetSessionLayer().subLayerPaths.remove(layer.identifier)
    assert len(got) == len(cli_points) == len(frames)
    for t, a, b in zip(frames, got, cli_points):
        assert a.dtype == np.float32 and np.array_equal(a, b), f"frame {t:g}"
    # the layer won (the mesh's own authored points are its rest pose), and what it adds
    # is more than the primary motion: the equality above compares secondary motion
    assert all(not np.array_equal(a, r) for a, r in zip(got, rig_only))
    assert max(augmented[1]["characters"][0]["secondary_displacement"]) > 0.01


def test_under_a_new_root_layer_it_composes_the_same(demo, augmented, cli_points):
    stage, prim, _, frames = demo
    over = usd.stage_over(stage, augmented[0])
    assert over.GetTimeCodesPerSecond() == stage.GetTimeCodesPerSecond()
    for t, a, b in zip(frames, _points(over, prim, frames), cli_points):
        assert np.array_equal(a, b), f"frame {t:g}"


def test_authored_through_the_edit_target_it_composes_the_same(demo, augmented, cli_points):
    """What a Houdini Python LOP does: the opinions authored on the active layer."""
    _, prim, disk, frames = demo
    stage = _in_memory(disk)  # a copy: this way changes the stage
    assert stage.GetEditTarget().GetLayer() == stage.GetRootLayer()
    assert usd.apply_to_edit_target(stage, augmented[0]) > 0
    assert list(stage.GetSessionLayer().subLayerPaths) == []
    for t, a, b in zip(frames, _points(stage, prim, frames), cli_points):
        assert np.array_equal(a, b), f"frame {t:g}"
    rel = stage.GetPrimAtPath(prim).GetRelationship("skel:skeleton")
    assert rel.GetTargets() == []  # bound to no skeleton: the baked points render


def _bar_asset() -> usd.SkelAsset:
    """A box bar along +x on two joints, its tip joint swinging round z and stopping."""
    xs = np.linspace(0.0, 2.0, 5)
    ring = np.array([[0, -0.2, -0.2], [0, 0.2, -0.2], [0, 0.2, 0.2], [0, -0.2, 0.2]])
    P = np.concatenate([ring + [x, 0, 0] for x in xs])
    quads = [[4 * s + k, 4 * s + (k + 1) % 4, 4 * s + (k + 1) % 4 + 4, 4 * s + k + 4]
             for s in range(4) for k in range(4)]
    w = np.clip(P[:, 0] - 0.5, 0.0, 1.0)

    def joint(angle):
        M = np.eye(4)
        c, s_ = np.cos(angle), np.sin(angle)
        M[:2, :2] = [[c, s_], [-s_, c]]  # row-vector convention
        M[3, 0] = 1.0
        return M

    angles = np.minimum(np.arange(8), 4) * 0.2
    bind = np.stack([np.eye(4), joint(0.0)])
    return usd.SkelAsset(
        joints=["a", "b"], joint_parents=[-1, 0], bind_transforms=bind, points=P,
        face_vertex_counts=np.full(len(quads), 4), face_vertex_indices=np.ravel(quads),
        joint_indices=np.tile([0, 1], (len(P), 1)), joint_weights=np.stack([1 - w, w], 1),
        animation=usd.JointAnimation(local_transforms=np.stack(
            [np.stack([np.eye(4), joint(a)]) for a in angles])))


def test_a_stage_authored_in_memory_runs_with_no_file_anywhere(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    stage = usd.skel_asset_stage(_bar_asset())
    assert stage.GetRootLayer().realPath == ""
    cfg = {"characters": [{"prim": "/Root/Body", "sim_mesh": {"type": "voxel", "resolution": 4},
                           "material": {"youngs_modulus": 2.0e3}}]}
    layer, report = augment_with_report(stage, cfg)
    (c,) = report["characters"]
    assert len(c["ms_per_frame"]) == 8 and max(c["secondary_displacement"]) > 0
    assert layer.GetAttributeAtPath("/Root/Body.points").GetInfo("timeSamples")
    assert list(tmp_path.iterdir()) == []


def test_a_new_root_layer_keeps_the_time_of_a_60_fps_stage(tmp_path):
    """A bare new root layer is at 24 time codes a second and would rescale a 60 fps
    input under it; stage_over gives it the original's rate."""
    stage = Usd.Stage.CreateInMemory("fps60.usda")
    stage.SetTimeCodesPerSecond(60)
    attr = UsdGeom.Mesh.Define(stage, "/M").GetPointsAttr()
    for t in (1, 2, 3):
        attr.Set([(float(t), 0.0, 0.0)], t)
    layer = Sdf.Layer.CreateAnonymous("over.usda")
    layer.timeCodesPerSecond = 60
    spec = Sdf.CreatePrimInLayer(layer, "/M")
    path = Sdf.AttributeSpec(spec, "points", Sdf.ValueTypeNames.Point3fArray).path
    for t in (1, 2, 3):
        layer.SetTimeSample(path, float(t), [(100.0 * t, 0.0, 0.0)])
    over = usd.stage_over(stage, layer)
    got = over.GetPrimAtPath("/M").GetAttribute("points")
    assert got.GetTimeSamples() == [1.0, 2.0, 3.0]
    assert [got.Get(t)[0][0] for t in (1, 2, 3)] == [100.0, 200.0, 300.0]
    bare = Sdf.Layer.CreateAnonymous("bare.usda")  # what the helper guards against
    bare.subLayerPaths.append(layer.identifier)
    bare.subLayerPaths.append(stage.GetRootLayer().identifier)
    assert Usd.Stage.Open(bare).GetPrimAtPath("/M").GetAttribute(
        "points").GetTimeSamples() != [1.0, 2.0, 3.0]


def test_the_stage_is_not_modified(augmented):
    before, after = augmented[2]
    assert after == before


def test_no_file_is_written_and_the_subspace_stays_in_memory(demo, tmp_path, monkeypatch):
    stage, prim, _, _ = demo
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SECONDARY_CACHE", raising=False)
    cfg = _config(prim, subspace={"type": "skinning_eigenmodes", "modes": 4, "clusters": 10})
    layer, report = augment_with_report(stage, cfg)
    (c,) = report["characters"]
    assert c["subspace"]["cache_file"] is None and c["subspace"]["cache"] == "built"
    assert layer.GetPrimAtPath(prim) and list(tmp_path.iterdir()) == []


def test_the_subspace_cache_goes_where_the_environment_says(demo, tmp_path, monkeypatch):
    stage, prim, _, _ = demo
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SECONDARY_CACHE", str(tmp_path / "cache"))
    cfg = _config(prim, subspace={"type": "skinning_eigenmodes", "modes": 4, "clusters": 10})
    (c,) = augment_with_report(stage, cfg).report["characters"]
    assert Path(c["subspace"]["cache_file"]).parent == tmp_path / "cache"
    assert [p.name for p in tmp_path.iterdir()] == ["cache"]


def test_progress_is_reported_and_false_cancels(demo):
    stage, prim, _, _ = demo
    calls = []
    augment(stage, _config(prim), progress=lambda *a: calls.append(a))
    n = FRAMES[1] - FRAMES[0] + 1
    assert calls == [(prim, i, n) for i in range(1, n + 1)]

    seen = []

    def stop_at_two(label, done, total):
        seen.append(done)
        return done < 2

    with pytest.raises(Cancelled, match="after 2 of"):
        augment(stage, _config(prim), progress=stop_at_two)
    assert seen == [1, 2]


@pytest.mark.parametrize("key", ["input", "output", "flatten"])
def test_input_output_and_flatten_are_refused(demo, key):
    stage, prim, _, _ = demo
    with pytest.raises(InputError, match=f"^{key}: "):
        augment(stage, _config(prim) | {key: "shot.usd" if key != "flatten" else True})


def test_a_bad_key_names_itself_and_the_fix(demo):
    stage, prim, _, _ = demo
    cfg = _config(prim)
    cfg["characters"][0]["materal"] = {"model": "arap"}
    with pytest.raises(InputError, match=r"characters\[0\]\.materal: unknown key "
                                         r"\(did you mean 'material'\?\)"):
        augment(stage, cfg)


def test_a_missing_prim_names_the_in_memory_stage(demo):
    stage, _, _, _ = demo
    with pytest.raises(InputError) as err:
        augment(stage, {"characters": [{"prim": "/Demo/nope"}]})
    assert str(err.value).startswith(stage.GetRootLayer().identifier + ": /Demo/nope: ")


def test_only_an_open_stage_and_a_mapping_are_taken(demo, tmp_path):
    stage, prim, disk, _ = demo
    with pytest.raises(TypeError, match="Usd.Stage"):
        augment(str(disk), _config(prim))
    with pytest.raises(TypeError, match="mapping"):
        augment(stage, [("frames", FRAMES)])


def test_a_tuple_in_the_config_reads_as_yaml_lists_would(demo):
    stage, prim, _, _ = demo
    cfg = _config(prim) | {"frames": (FRAMES[0], FRAMES[0] + 1)}
    assert augment_with_report(stage, cfg).report["frames"] == [FRAMES[0], FRAMES[0] + 1.0]


def test_numpy_values_in_the_config_read_as_python_numbers(demo):
    """A DCC script's np.float32 modulus, np.int64 resolution and ndarray frames."""
    stage, prim, _, _ = demo
    cfg = {"frames": np.array([FRAMES[0], FRAMES[0] + 1]),
           "characters": [{"prim": prim, "sim_mesh": {"type": "voxel",
                                                       "resolution": np.int64(5)},
                           "material": {"youngs_modulus": np.float32(2.0e4)}}]}
    rep = augment_with_report(stage, cfg).report
    assert rep["frames"] == [FRAMES[0], FRAMES[0] + 1.0]
    assert rep["characters"][0]["material"]["youngs_modulus"] == 2.0e4


def _python(code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_import_pipeline_imports_no_pxr(tmp_path):
    res = _python("import sys, pipeline; assert 'pxr' not in sys.modules; "
                  "from pipeline import augment; assert 'pxr' in sys.modules", tmp_path)
    assert res.returncode == 0, res.stderr


def test_the_command_line_without_pxr_says_what_to_install(demo, tmp_path):
    _, prim, disk, _ = demo
    shot = tmp_path / "shot.yaml"
    shot.write_text(yaml.safe_dump(_config(prim) | {"input": str(disk),
                                                    "output": str(tmp_path / "out.usdc")}))
    res = _python("import sys; sys.modules['pxr'] = None\n"
                  "from pipeline.cli import main\n"
                  f"sys.exit(main(['run', {str(shot)!r}]))", tmp_path)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert "install secondary[usd]" in res.stderr and "DCC" in res.stderr
    assert not (tmp_path / "out.usdc").exists() and not report_path(tmp_path / "out.usdc").exists()


def test_logged_warnings_are_returned_in_the_report(demo, tmp_path, monkeypatch, caplog):
    """Issue 16, defect 19: what the run only logged comes back in the report (this
    thread's), and still goes to Python logging as it did."""
    import logging
    import threading

    stage, prim, _, _ = demo
    monkeypatch.chdir(tmp_path)
    blocked = tmp_path / "a_file"          # the cache folder cannot be made: a warning
    blocked.write_text("")
    monkeypatch.setenv("SECONDARY_CACHE", str(blocked))
    cfg = _config(prim, subspace={"type": "skinning_eigenmodes", "modes": 4, "clusters": 10})

    def progress(label, done, total):
        if done == 1:                      # one warning from this thread, one from another
            logging.getLogger("pipeline.test").warning("from the caller's thread")
            t = threading.Thread(target=logging.getLogger("pipeline.test").warning,
                                 args=("from another thread",))
            t.start()
            t.join()

    layer, report = augment_with_report(stage, cfg, progress=progress)
    kept = report["log_warnings"]
    assert any("could not write the subspace cache" in w and str(blocked) in w for w in kept)
    assert "WARNING pipeline.test: from the caller's thread" in kept
    assert not any("another thread" in w for w in kept)
    # logging gets them as before, and no handler is left behind
    assert any("could not write the subspace cache" in r.getMessage() for r in caplog.records)
    assert logging.getLogger("pipeline").handlers == []


def test_a_clean_run_logs_no_warnings(augmented):
    assert augmented[1]["log_warnings"] == []


@pytest.mark.parametrize("make", ["mapping", "list", "deep", "shared"])
def test_a_config_that_contains_itself_is_an_input_error(make):
    """Issue 16 (11): a config dict that contains itself raised RecursionError."""
    config: dict = {"frames": [1, 2]}
    if make == "mapping":
        config["defaults"] = config
    elif make == "list":
        config["characters"] = [{"prim": "/A"}]
        config["characters"].append(config["characters"])
    elif make == "deep":
        inner = config
        for _ in range(5000):
            inner["defaults"] = {}
            inner = inner["defaults"]
    else:  # a billion laughs of shared lists: bounded work, refused
        level = ["x"] * 10
        for _ in range(9):
            level = [level] * 10
        config["characters"] = level
    with pytest.raises(InputError, match="config"):
        augment(Usd.Stage.CreateInMemory(), config)
