"""What a result depends on (pipeline.output.provenance, pipeline.usd.stage_files) and the
cache/report pair (pipeline.output.pair): the report carries the digest of the cache beside
it and the effective config's, and an output is up to date exactly when the config (with
command-line overrides), every file the input stage opens and the version are unchanged."""

from __future__ import annotations

import json
import os

import pytest
from pxr import Sdf, Usd, UsdGeom, UsdUtils

from pipeline import usd
from pipeline.config.shot import shot_from_dict
from pipeline.output.provenance import provenance_of, up_to_date
from pipeline.output.pair import OutputPair
from pipeline.output.report import report_path
from pipeline.shot.run import run_shot

from tests.pipeline.batch.helpers import demo_cache, sha, shot_data, temporaries


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return demo_cache(tmp_path_factory.mktemp("prov"))


def _stage_with_every_kind_of_dependency(d):
    def layer(name, prim):
        s = Usd.Stage.CreateNew(str(d / name))
        UsdGeom.Xform.Define(s, prim)
        s.SetDefaultPrim(s.GetPrimAtPath(prim))
        s.GetRootLayer().Save()

    for name, prim in (("sub.usda", "/S"), ("ref.usda", "/R"), ("pay.usda", "/P"),
                       ("inpkg.usda", "/Z"), ("clip.usda", "/C")):
        layer(name, prim)
    assert UsdUtils.CreateNewUsdzPackage(str(d / "inpkg.usda"), str(d / "pkg.usdz"))
    s = Usd.Stage.CreateNew(str(d / "shot.usda"))
    s.GetRootLayer().subLayerPaths.append("./sub.usda")
    s.DefinePrim("/A").GetReferences().AddReference("./ref.usda")
    s.DefinePrim("/B").GetPayloads().AddPayload("./pay.usda")
    s.DefinePrim("/Z").GetReferences().AddReference("./pkg.usdz")
    clips = Usd.ClipsAPI(s.DefinePrim("/Cl"))
    clips.SetClipAssetPaths([Sdf.AssetPath("./clip.usda")])
    clips.SetClipPrimPath("/C")
    clips.SetClipActive([(1.0, 0)])
    clips.SetClipTimes([(1.0, 1.0)])
    s.GetRootLayer().Save()
    return d / "shot.usda"


def test_stage_files_lists_every_layer_the_stage_opens(tmp_path):
    shot = _stage_with_every_kind_of_dependency(tmp_path)
    names = [p.name for p in usd.stage_files(shot)]
    assert names == ["clip.usda", "pay.usda", "pkg.usdz", "ref.usda", "shot.usda", "sub.usda"]


def test_the_effective_config_has_the_overrides_and_not_the_output(tmp_path, cache):
    shot = shot_from_dict(shot_data(cache, "a.usdc"), tmp_path / "s.yaml")
    moved = shot.with_overrides(output=tmp_path / "elsewhere.usdc")
    assert moved.digest() == shot.digest()
    assert shot.with_overrides(frames=(1, 4)).digest() != shot.digest()
    assert shot.with_overrides(frames=(1, 6)).digest() == shot.digest()  # the config's own
    assert shot.with_overrides(checkpoint_every=3).digest() != shot.digest()


def test_report_and_layer_record_the_provenance(tmp_path, cache):
    shot = shot_from_dict(shot_data(cache, "o.usdc"), tmp_path / "s.yaml").with_overrides(
        frames=(1, 4))
    report = run_shot(shot)
    assert report["cache_sha256"] == sha(shot.output)
    prov = report["provenance"]
    assert prov["config_sha256"] == shot.digest()
    assert prov["overrides"] == {"frames": [1.0, 4.0]}
    assert prov["inputs"] == {str(cache.resolve()): sha(cache)}
    data = Sdf.Layer.OpenAsAnonymous(str(shot.output)).customLayerData
    assert data["secondary:config_sha256"] == shot.digest()
    assert data["secondary:inputs_sha256"] == prov["inputs_sha256"]
    assert json.loads(report_path(shot.output).read_text()) == report


def test_up_to_date_until_something_it_depends_on_changes(tmp_path, cache):
    import shutil

    src = tmp_path / "anim.usdc"
    shutil.copy(cache, src)
    shot = shot_from_dict(shot_data(src, "o.usdc"), tmp_path / "s.yaml")
    assert up_to_date(shot).reason == "no output yet"
    run_shot(shot)
    assert up_to_date(shot)
    assert not up_to_date(shot.with_overrides(frames=(1, 5)))
    changed = shot_from_dict(shot_data(src, "o.usdc", resolution=5), tmp_path / "s.yaml")
    assert up_to_date(changed).reason == "the effective config changed"
    # the same bytes again (a touch) is still up to date; other bytes are not
    os.utime(src)
    assert up_to_date(shot)
    with open(src, "ab") as f:
        f.write(b"\0")
    assert up_to_date(shot).reason == "input changed (anim.usdc)"


def test_a_cache_beside_another_runs_report_is_not_up_to_date(tmp_path, cache):
    shot = shot_from_dict(shot_data(cache, "o.usdc"), tmp_path / "s.yaml")
    run_shot(shot)
    rep = report_path(shot.output)
    old = rep.read_text()
    run_shot(shot.with_overrides(frames=(1, 3)))
    rep.write_text(old)  # what a kill between the two renames would leave
    assert up_to_date(shot).reason == "the cache is not the one its report describes"


def test_an_interrupted_publish_leaves_the_previous_pair_and_no_temporary(tmp_path):
    out = tmp_path / "o.usdc"
    out.write_bytes(b"old cache")
    report_path(out).write_text("{}")
    tmp = tmp_path / ".o.usdc.abc.tmp.usdc"
    tmp.write_bytes(b"new cache")
    with pytest.raises(KeyboardInterrupt):
        with OutputPair(out) as pair:
            pair.stage_cache(tmp, out)
            pair.stage_report({"shot": "x"})
            raise KeyboardInterrupt
    assert out.read_bytes() == b"old cache" and report_path(out).read_text() == "{}"
    assert temporaries(tmp_path) == []


def _dead_pid() -> int:
    """The pid of a process that has exited."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_only_temporaries_whose_writer_is_gone_are_cleaned(tmp_path, cache):
    from pipeline.files.atomic import _HOST

    shot = shot_from_dict(shot_data(cache, "o.usdc", frames=(1, 2)), tmp_path / "s.yaml")
    dead = _dead_pid()
    stale = [tmp_path / f".o.usdc.{_HOST}.{dead}.0badc0de.tmp.usdc",
             tmp_path / f".o.usdc.report.json.{_HOST}.{dead}.12345678.tmp.json"]
    live = tmp_path / f".o.usdc.{_HOST}.{os.getpid()}.abcdef01.tmp.usdc"   # a run still writing
    remote = tmp_path / f".o.usdc.otherhost.{dead}.abcdef02.tmp.usdc"     # a shared file system
    other = tmp_path / ".someone-else.tmp"
    for p in stale + [live, remote, other]:
        p.write_bytes(b"")
    run_shot(shot)
    assert [p.exists() for p in stale] == [False, False]
    assert live.exists() and remote.exists() and other.exists()


def test_provenance_lists_sim_mesh_files(tmp_path, cache):
    from tests.conftest import box_tets

    X, T = box_tets(2, 2, 2, size=(0.4, 0.4, 0.4), origin=(-0.2, -0.2, -0.2))
    mesh = tmp_path / "sim.mesh"
    lines = ["MeshVersionFormatted 1", "Dimension 3", "Vertices", str(len(X))]
    lines += [f"{x} {y} {z} 0" for x, y, z in X]
    lines += ["Tetrahedra", str(len(T))] + [" ".join(str(i + 1) for i in t) + " 0" for t in T]
    mesh.write_text("\n".join(lines + ["End"]))
    data = shot_data(cache, "o.usdc")
    data["characters"][0]["sim_mesh"] = {"type": "file", "path": "sim.mesh"}
    prov = provenance_of(shot_from_dict(data, tmp_path / "s.yaml"))
    assert set(prov.inputs) == {str(cache.resolve()), str(mesh.resolve())}
