"""Small inputs for the bad-input, golden and determinism tests: the demo character as a
UsdSkel cache (with any of its fields replaced), stages that open it as a sublayer,
reference, payload or value clip, and copies of the sphere reference scene under other
names."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd

from pipeline.demo.character import build_demo_character
from pipeline.demo.shot import demo_asset  # noqa: F401 (the tests' demo, by field)
from pipeline.usd import write_skel_asset
from tests.conftest import require_asset

#: the demo's mesh prim and SkelRoot
DEMO_PRIM = "/Demo/blob"
DEMO_ROOT = "/Demo"


def write_demo(path: Path, **over) -> Path:
    """The demo cache (its fields replaced by ``over``) written to ``path``."""
    write_skel_asset(path, demo_asset(**over))
    return Path(path)


#: a sim mesh of a few cells: enough to build everything, fast to simulate
COARSE = {"sim_mesh": {"type": "voxel", "resolution": 4}}


def coarse_demo_shot(tmp_path: Path, demo: Path, **defaults) -> Path:
    """A shot config of the demo cache ``demo``, frames 1-3, on the :data:`COARSE` sim mesh
    with ``defaults`` over it, output under ``tmp_path / "out"``."""
    from tests.conftest import write_shot

    return write_shot(tmp_path / "shot.yaml", input=demo, output=tmp_path / "out" / "o.usdc",
                      frames=[1, 3], defaults=COARSE | defaults)


def zero_weights() -> dict:
    """``over`` for a demo whose skinning weights are all zero."""
    return {"joint_weights": np.zeros_like(np.asarray(build_demo_character().joint_weights,
                                                      dtype=float))}


def coincident_points() -> dict:
    """``over`` for a demo whose points all coincide."""
    P = np.asarray(build_demo_character().points, dtype=float)
    return {"points": np.zeros_like(P) + 0.1}


def with_time_codes_per_second(src: Path, dst: Path, tcps: float) -> Path:
    """A binary copy of ``src`` whose layer says ``timeCodesPerSecond = tcps`` (the text
    format refuses such a value; a crate file carries it)."""
    layer = Sdf.Layer.CreateNew(str(dst))
    layer.TransferContent(Sdf.Layer.FindOrOpen(str(src)))
    layer.timeCodesPerSecond = tcps
    layer.Save()
    return dst


def opening_stage(kind: str, folder: Path, anim: Path) -> tuple[Path, Path]:
    """A stage in ``folder`` that opens a layer as a ``sublayer``, ``reference``,
    ``payload`` or value ``clip``; returns (the stage, that layer). The character is
    ``anim`` (sublayered, referenced or payloaded at ``/Demo``; for a clip, referenced,
    and a copy of it is the clip of another prim)."""
    path = folder / f"shot_{kind}.usda"
    rel = "./" + anim.name
    if kind == "sublayer":
        layer = Sdf.Layer.CreateNew(str(path))
        layer.subLayerPaths.append(rel)
        layer.startTimeCode, layer.endTimeCode, layer.timeCodesPerSecond = 1, 48, 24
        layer.Save()
        return path, anim
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(48)
    prim = stage.DefinePrim(DEMO_ROOT)
    opened = anim
    if kind == "payload":
        prim.GetPayloads().AddPayload(rel, DEMO_ROOT)
    else:
        prim.GetReferences().AddReference(rel, DEMO_ROOT)
    if kind == "clip":
        opened = folder / f"clip_{anim.name}"
        shutil.copy(anim, opened)
        clips = Usd.ClipsAPI(stage.DefinePrim("/Clipped"))
        clips.SetClipAssetPaths([Sdf.AssetPath("./" + opened.name)])
        clips.SetClipPrimPath(DEMO_ROOT + "/blob")
        clips.SetClipActive([(1.0, 0.0)])
        clips.SetClipTimes([(1.0, 1.0), (48.0, 48.0)])
    stage.GetRootLayer().Save()
    return path, opened


def sphere_copy(folder: Path, name: str) -> Path:
    """The sphere reference scene copied into ``folder`` with its JSON named
    ``name.json`` (its other files keep their names)."""
    src = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    folder.mkdir(parents=True, exist_ok=True)
    for f in src.parent.iterdir():
        if f.suffix != ".json":
            shutil.copy(f, folder / f.name)
    dst = folder / f"{name}.json"
    shutil.copy(src, dst)
    if (folder / "sphere.obj").exists() and name != "sphere":
        shutil.copy(folder / "sphere.obj", folder / f"{name}.obj")
    return dst
