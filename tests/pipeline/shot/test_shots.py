"""End-to-end tests of whole shots: a YAML config in, an augmented cache and a report out.

Every shot runs through the public entry points (``pipeline.config.shot.load_shot`` and
``pipeline.shot.run.run_shot``, or ``pipeline.cli.main`` where an exit code is checked), writes
only under ``tmp_path``, and is inspected with pxr directly. Third-party data is read
from ../shared/assets through ``require_asset`` (the test skips when it is absent) and
hashed before and after the run: inputs are never modified. Small inputs for bad-input
cases and point caches are built here with pxr.

These are the acceptance criteria of the project's issues:

1. reference scenes (sphere, elephant) end to end;
2. UsdSkel shots on the OpenUSD and usd-wg assets;
3. secondary motion off reproduces Pixar's baked baseline;
4. stiff and soft materials;
5. bad input exits 2 naming the file, key or prim, and leaves nothing behind;
6. a point cache driven by a handle rig.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from pipeline import usd
from pipeline.cli import main as cli_main
from pipeline.config.shot import load_shot
from pipeline.shot.run import run_shot
from pipeline.output.report import report_path
from tests.conftest import require_asset, sha256, write_shot
from tests.pipeline.usd.helpers import skinned_targets

#: the constraint residual every frame must stay below (docs/report.md, constraint_residual)
RESIDUAL = 1e-8

#: report keys that docs/report.md makes public
REPORT_KEYS = {"shot", "input", "output", "frames", "characters", "solver", "versions"}
CHARACTER_KEYS = {"prim", "ms_per_frame", "newton_iterations", "constraint_residual",
                  "secondary_displacement", "warnings"}
PER_FRAME_KEYS = ("ms_per_frame", "newton_iterations", "constraint_residual",
                  "secondary_displacement")


# ------------------------------------------------------------------------------------------
# Helpers
# ------------------------------------------------------------------------------------------






def run(shot_yaml: Path) -> dict:
    return run_shot(load_shot(shot_yaml))


def check_report(rep: dict, output: Path, n_frames: int, frames=None) -> None:
    """The public keys of docs/report.md, one entry per frame, finite numbers, and the report
    file beside the output equal to the returned report."""
    assert REPORT_KEYS <= set(rep), f"missing report keys {REPORT_KEYS - set(rep)}"
    assert Path(rep["output"]) == Path(output)
    assert Path(rep["input"]).exists()
    if frames is not None:
        assert rep["frames"] == [float(frames[0]), float(frames[1])]
    assert isinstance(rep["solver"], dict) and isinstance(rep["versions"], dict)
    assert rep["characters"], "no characters in the report"
    for c in rep["characters"]:
        assert CHARACTER_KEYS <= set(c), f"{c.get('prim')}: missing {CHARACTER_KEYS - set(c)}"
        for key in PER_FRAME_KEYS:
            assert len(c[key]) == n_frames, f"{c['prim']}: {key} has {len(c[key])} entries"
            assert all(math.isfinite(v) for v in c[key]), f"{c['prim']}: {key} not finite"
        assert isinstance(c["warnings"], list)
    on_disk = json.loads(report_path(output).read_text())
    assert on_disk == json.loads(json.dumps(rep))


def check_simulated(c: dict, lo: float | None = None, hi: float | None = None) -> None:
    """Converged every frame, constraint kept every frame, secondary motion in (lo, hi)."""
    assert all(c["converged"]), f"{c['prim']}: frames not converged: {c['converged']}"
    worst = max(c["constraint_residual"])
    assert worst < RESIDUAL, f"{c['prim']}: constraint residual {worst:.3g}"
    top = max(c["secondary_displacement"])
    if lo is not None:
        assert top > lo, f"{c['prim']}: secondary motion {top:.3g} not above {lo:g}"
    if hi is not None:
        assert top < hi, f"{c['prim']}: secondary motion {top:.3g} not below {hi:g}"


def points_samples(stage: Usd.Stage, prim: str) -> list:
    return UsdGeom.Mesh(stage.GetPrimAtPath(prim)).GetPointsAttr().GetTimeSamples()


def to_world(local: np.ndarray, M: np.ndarray) -> np.ndarray:
    """(F, n, 3) local points by (F, 4, 4) row-vector local-to-world."""
    return np.einsum("fnk,fkl->fnl", local, M[:, :3, :3]) + M[:, None, 3, :3]


def assert_nothing_written(out_dir: Path) -> None:
    left = sorted(p.name for p in out_dir.rglob("*")) if out_dir.exists() else []
    assert not left, f"a failed run left files behind: {left}"


# ------------------------------------------------------------------------------------------
# 1. Reference scenes
# ------------------------------------------------------------------------------------------


def _reference_shot(tmp_path, name, frames):
    scene = require_asset("complementary-dynamics-cpp", name, f"{name}.json")
    hashes = {p: sha256(p) for p in scene.parent.iterdir() if p.is_file()}
    out = tmp_path / "out" / f"{name}_secondary.usdc"
    shot = write_shot(tmp_path / f"{name}.yaml", input=scene, output=out, frames=frames)
    rep = run(shot)
    assert {p: sha256(p) for p in hashes} == hashes, "a reference scene file was modified"
    return scene, out, rep


@pytest.mark.parametrize("name, frames, n_frames", [
    ("sphere", None, 30),           # all of its 30 frames (the default range)
    ("elephant", [0, 59], 60),      # its first 60 frames (~10-20 s)
])
def test_reference_scene_end_to_end(tmp_path, name, frames, n_frames):
    scene, out, rep = _reference_shot(tmp_path, name, frames)
    check_report(rep, out, n_frames, frames=[0, n_frames - 1])
    assert rep["shot"] == name
    (c,) = rep["characters"]
    check_simulated(c, lo=1e-3, hi=1.0)
    assert len(c["converged"]) == n_frames

    stage = Usd.Stage.Open(str(out))
    assert stage is not None
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 1
    attr = UsdGeom.Mesh(meshes[0]).GetPointsAttr()
    assert attr.GetTimeSamples() == [float(f) for f in range(n_frames)]
    P = np.stack([np.asarray(attr.Get(float(f)), dtype=float) for f in range(n_frames)])
    assert np.isfinite(P).all()
    n_faces = len(UsdGeom.Mesh(meshes[0]).GetFaceVertexCountsAttr().Get())
    assert n_faces > 0 and P.shape[1] > 3
    # the cache moves (the rig's animation is in it) and stays the size of the scene
    size = np.linalg.norm(P[0].max(0) - P[0].min(0))
    assert np.abs(P - P[0]).max() > 1e-3 * size
    assert np.abs(P).max() < 10 * (np.abs(P[0]).max() + size)
    # written in the scene's own units: the first frame (the rest pose, u_c = 0) is the
    # render surface of the scene's .obj
    obj = scene.with_suffix(".obj")
    V = np.array([ln.split()[1:4] for ln in obj.read_text().splitlines()
                  if ln.startswith("v ")], dtype=float)
    np.testing.assert_allclose(P[0], V, rtol=0, atol=1e-6 * size)


# ------------------------------------------------------------------------------------------
# 2. USD shots
# ------------------------------------------------------------------------------------------

USD_SHOTS = {
    # asset: (frame range or None for the stage's, defaults for every character)
    "openusd/skinnedArm.usda": (None, None),
    "openusd/test_lbs.usda": ([1, 6], None),
    "openusd/bakeSkinning/lbs.usda": ([1, 8], None),
    "usd-wg/RiggedSimple/RiggedSimple.usdz": (None, None),
    "usd-wg/RiggedFigure/RiggedFigure.usdz": (None, None),   # two keys, 31 frames
    "usd-wg/CesiumMan/CesiumMan.usdz": ([1, 8], {"sim_mesh": {"type": "voxel",
                                                              "resolution": 10}}),
}


@pytest.mark.parametrize("rel", list(USD_SHOTS))
def test_usd_shot_end_to_end(tmp_path, rel):
    src = require_asset(*rel.split("/"))
    frames, defaults = USD_SHOTS[rel]
    digest = sha256(src)
    out = tmp_path / "out" / (src.stem + "_secondary.usdc")
    # outside_range: rig, so that the frames outside the shot carry the rig's motion,
    # checked below (the default layer holds the shot's frames only: test_layer_range.py)
    rep = run(write_shot(tmp_path / "shot.yaml", input=src, output=out, frames=frames,
                         defaults=defaults, outside_range="rig"))
    assert sha256(src) == digest, "the input file was modified"

    in_stage = Usd.Stage.Open(str(src))
    if frames is None:
        frames = [in_stage.GetStartTimeCode(), in_stage.GetEndTimeCode()]
    sim_frames = [float(f) for f in np.arange(frames[0], frames[1] + 0.5)]
    check_report(rep, out, len(sim_frames), frames=frames)
    prims = [c["prim"] for c in rep["characters"]]
    for c in rep["characters"]:
        check_simulated(c, hi=1.0)

    # the output opens, sublayers its input and holds only 'over' specs
    layer = Sdf.Layer.FindOrOpen(str(out))
    (sub,) = list(layer.subLayerPaths)
    assert (out.parent / sub).resolve() == src.resolve()
    specs = []
    layer.Traverse(layer.pseudoRoot.path, lambda p: specs.append(p) if p.IsPrimPath() else None)
    assert specs and all(layer.GetPrimAtPath(p).specifier == Sdf.SpecifierOver for p in specs)

    # it composes over the input: every prim of the input is there, with its type
    stage = Usd.Stage.Open(str(out))
    assert stage is not None
    for p in in_stage.TraverseAll():
        q = stage.GetPrimAtPath(p.GetPath())
        assert q and q.GetTypeName() == p.GetTypeName(), f"{p.GetPath()} lost in the output"
    assert stage.GetTimeCodesPerSecond() == in_stage.GetTimeCodesPerSecond()
    assert UsdGeom.GetStageMetersPerUnit(stage) == UsdGeom.GetStageMetersPerUnit(in_stage)

    # skinning is off for the overridden meshes, and they have a sample at every frame
    targets = skinned_targets(stage)
    before = skinned_targets(in_stage)
    chars = {c.prim: c for c in usd.read_characters(src)[0]}
    for prim in prims:
        assert prim in before
        assert prim not in targets, f"{prim} is still skinned by UsdSkel in the output"
        assert not UsdSkel.BindingAPI(stage.GetPrimAtPath(prim)).GetInheritedSkeleton()
        assert set(sim_frames) <= set(points_samples(stage, prim))
        # the written points are the primary motion plus the secondary motion the
        # report states, and nothing else
        ch = chars[prim]
        local = usd.read_points(out, prim, ch.frames)
        assert np.isfinite(local).all()
        world = to_world(local, ch.mesh_to_world)
        d = np.linalg.norm(world - ch.primary_points, axis=2).max(axis=1) / ch.extent_diagonal
        in_range = (ch.frames >= frames[0]) & (ch.frames <= frames[1])
        rep_c = next(c for c in rep["characters"] if c["prim"] == prim)
        np.testing.assert_allclose(d[in_range], rep_c["secondary_displacement"],
                                   rtol=1e-3, atol=1e-5)
        # outside the simulated range the points keep the primary motion
        assert (d[~in_range] < 1e-5).all()


def test_meshes_beside_curves_and_rigid_gprims_note_the_skipped_prims(tmp_path):
    src = require_asset("openusd", "bakeSkinning", "lbs.usda")
    out = tmp_path / "out" / "lbs.usda"
    rep = run(write_shot(tmp_path / "shot.yaml", input=src, output=out, frames=[1, 2]))
    assert {c["prim"] for c in rep["characters"]} == {
        "/Root/Mesh", "/Root/MeshWithNormals", "/Root/MeshWithFaceVaryingNormals"}
    notes = " ".join(rep["notes"])
    for skipped in ("/Root/Curves", "/Root/Sphere", "/Root/Cube", "/Root/Cylinder"):
        assert skipped in notes, f"no note about {skipped}: {rep['notes']}"
    stage = Usd.Stage.Open(str(out))
    # the curves are not simulated: UsdSkel still skins them from the input
    assert "/Root/Curves" in skinned_targets(stage)
    assert out.read_bytes().startswith(b"#usda")


# ------------------------------------------------------------------------------------------
# 3. Secondary motion off reproduces Pixar's baked baseline
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("how", ["defaults", "characters"])
def test_secondary_off_reproduces_the_baked_baseline(tmp_path, how):
    src = require_asset("openusd", "bakeSkinning", "lbs.usda")
    base = require_asset("openusd", "bakeSkinning", "baseline", "lbs.baked.usda")
    digest = sha256(src)
    out = tmp_path / "out" / "lbs_off.usdc"
    if how == "defaults":
        cfg = dict(defaults={"enabled": False})
    else:
        cfg = dict(characters=[{"prim": p, "enabled": False} for p in
                               ("/Root/Mesh", "/Root/MeshWithNormals",
                                "/Root/MeshWithFaceVaryingNormals")])
    rep = run(write_shot(tmp_path / "shot.yaml", input=src, output=out, **cfg))
    assert sha256(src) == digest
    check_report(rep, out, 30, frames=[1, 30])
    for c in rep["characters"]:
        assert max(c["secondary_displacement"]) == 0.0

    stage = Usd.Stage.Open(str(out))
    ref = Usd.Stage.Open(str(base))
    meshes = [p for p in ref.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 3
    for p in meshes:
        ref_attr = UsdGeom.Mesh(p).GetPointsAttr()
        times = ref_attr.GetTimeSamples()
        assert times == [float(t) for t in range(1, 31)]
        attr = UsdGeom.Mesh(stage.GetPrimAtPath(p.GetPath())).GetPointsAttr()
        for t in times:
            want = np.asarray(ref_attr.Get(t), dtype=np.float64)
            got = np.asarray(attr.Get(t), dtype=np.float64)
            tol = 4 * np.finfo(np.float32).eps * max(1.0, np.abs(want).max())
            np.testing.assert_allclose(got, want, rtol=0, atol=tol,
                                       err_msg=f"{p.GetPath()} at frame {t:g}")


# ------------------------------------------------------------------------------------------
# 4. Stiff and soft materials
# ------------------------------------------------------------------------------------------

MATERIAL_SHOTS = {
    "sphere": ("complementary-dynamics-cpp/sphere/sphere.json", None),
    "RiggedSimple": ("usd-wg/RiggedSimple/RiggedSimple.usdz", None),
    "skinnedArm": ("openusd/skinnedArm.usda", [1, 5]),
    "CesiumMan": ("usd-wg/CesiumMan/CesiumMan.usdz", [1, 3]),
}


def _material_shot(tmp_path, which, youngs_modulus, frames=None):
    rel, default_frames = MATERIAL_SHOTS[which]
    src = require_asset(*rel.split("/"))
    material = {"youngs_modulus": youngs_modulus}
    cfg = ({"characters": [{"material": material}]} if src.suffix == ".json"
           else {"defaults": {"material": material}})
    out = tmp_path / "out" / "mat.usdc"
    rep = run(write_shot(tmp_path / "shot.yaml", input=src, output=out,
                         frames=frames or default_frames, **cfg))
    (c,) = rep["characters"]
    assert c["material"]["youngs_modulus"] == youngs_modulus
    return c


# (RiggedSimple is left out here: it is a 9.6 m tall cylinder, and at E=1e12 its inertia
# alone still gives 3e-6 of its size, scaling as 1/E: physics, not a fault. The sphere is
# below, with ``rest_shape: rig``.)
@pytest.mark.parametrize("which", [
    "skinnedArm",
    "CesiumMan",  # the rig inverts some of its voxel tets: strain from the inverted shape
])
def test_stiff_material_makes_the_secondary_motion_vanish(tmp_path, which):
    c = _material_shot(tmp_path, which, 1.0e12)
    assert all(c["converged"])
    assert max(c["secondary_displacement"]) < 1e-6


def test_stiff_reference_scene_with_strain_from_the_rig_follows_the_rig(tmp_path):
    """``rest_shape: rig`` (strain measured from the rig's deformed shape) makes a stiff
    reference scene follow its rig, as a stiff USD character does by default."""
    src = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    out = tmp_path / "out" / "stiff.usdc"
    rep = run(write_shot(tmp_path / "shot.yaml", input=src, output=out,
                         characters=[{"material": {"youngs_modulus": 1.0e12},
                                      "rest_shape": "rig"}]))
    (c,) = rep["characters"]
    assert all(c["converged"])
    assert max(c["secondary_displacement"]) < 1e-6


def test_stiff_reference_scene_keeps_the_reference_convention(tmp_path):
    """By default a reference scene keeps the reference's convention, strain measured from
    the rest shape on u_r + u_c: a stiff u_c is then the quasi-static relaxation of the
    rig's own LBS strain, the same at every large stiffness, and not zero while the rig
    moves (so criterion "stiff makes the motion vanish" needs ``rest_shape: rig`` there)."""
    a = _material_shot(tmp_path / "a", "sphere", 1.0e10)
    b = _material_shot(tmp_path / "b", "sphere", 1.0e12)
    moving = slice(1, 18)
    assert max(b["secondary_displacement"][moving]) > 1e-2
    np.testing.assert_allclose(a["secondary_displacement"][moving],
                               b["secondary_displacement"][moving], rtol=1e-3)


def test_stiff_material_keeps_the_constraint(tmp_path):
    """E=1e12 on skinnedArm (cm units): every frame converged with the constraint kept
    (it once reported convergence with a residual of 5e-6 to 3e-5)."""
    c = _material_shot(tmp_path, "skinnedArm", 1.0e12)
    check_simulated(c)


@pytest.mark.parametrize("which", ["sphere", "RiggedSimple"])
@pytest.mark.parametrize("youngs_modulus", [1.0e3, 1.0e4])
def test_soft_material_gives_visible_motion(tmp_path, which, youngs_modulus):
    c = _material_shot(tmp_path, which, youngs_modulus)
    check_simulated(c, lo=1e-3, hi=1.0)


def test_softer_material_moves_more_where_inertia_dominates(tmp_path):
    """On the sphere the rig stops at frame 20: after that only inertia drives u_c, and a
    soft body keeps swinging while a stiff one settles (and the numbers differ at all)."""
    soft = _material_shot(tmp_path / "soft", "sphere", 1.0e3)
    stiff = _material_shot(tmp_path / "stiff", "sphere", 1.0e8)
    tail_soft = max(soft["secondary_displacement"][24:])
    tail_stiff = max(stiff["secondary_displacement"][24:])
    assert tail_soft > 1e-2
    assert tail_stiff < 1e-4 * tail_soft


# ------------------------------------------------------------------------------------------
# 5. Bad input: exit 2, a message naming the file, key or prim, nothing left behind
# ------------------------------------------------------------------------------------------


def _run_cli_expecting(tmp_path, capsys, shot: Path, code: int, *names: str) -> str:
    rc = cli_main(["run", str(shot), "-q"])
    err = capsys.readouterr().err
    assert rc == code, f"exit code {rc}, stderr: {err}"
    for name in names:
        assert name in err, f"{name!r} not named in: {err}"
    assert "Traceback" not in err
    assert_nothing_written(tmp_path / "out")
    return err


def test_missing_usd_input_file(tmp_path, capsys):
    missing = tmp_path / "caches" / "nope.usdc"
    shot = write_shot(tmp_path / "shot.yaml", input=missing, output=tmp_path / "out" / "o.usdc")
    _run_cli_expecting(tmp_path, capsys, shot, 2, str(missing))


def test_missing_reference_scene_file(tmp_path, capsys):
    missing = tmp_path / "scenes" / "nope.json"
    shot = write_shot(tmp_path / "shot.yaml", input=missing, output=tmp_path / "out" / "o.usdc")
    _run_cli_expecting(tmp_path, capsys, shot, 2, str(missing))


def test_missing_prim(tmp_path, capsys):
    src = require_asset("usd-wg", "RiggedSimple", "RiggedSimple.usdz")
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=tmp_path / "out" / "o.usdc",
                      characters=[{"prim": "/RiggedSimple/NoSuchMesh"}])
    _run_cli_expecting(tmp_path, capsys, shot, 2, "/RiggedSimple/NoSuchMesh", src.name)


@pytest.mark.parametrize("prim", ["/Root/Curves", "/Root/Sphere", "/Root/Skeleton"])
def test_prim_that_is_not_a_mesh(tmp_path, capsys, prim):
    src = require_asset("openusd", "bakeSkinning", "lbs.usda")
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=tmp_path / "out" / "o.usdc",
                      characters=[{"prim": prim, "handles": [{"position": [0, 0, 0]}]}])
    err = _run_cli_expecting(tmp_path, capsys, shot, 2, prim, src.name)
    assert "mesh" in err.lower()


@pytest.mark.parametrize("where, bad, suggestion", [
    ("top", "frame", "frames"),
    ("character", "materail", "material"),
    ("material", "youngs_modulous", "youngs_modulus"),
    ("solver", "tolerence", "tolerance"),
    ("defaults", "dampnig", "damping"),
])
def test_unknown_config_key_suggests_the_nearest(tmp_path, capsys, where, bad, suggestion):
    src = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    cfg = dict(input=str(src), output=str(tmp_path / "out" / "o.usdc"))
    if where == "top":
        cfg[bad] = [0, 3]
    elif where == "character":
        cfg["characters"] = [{bad: {"model": "arap"}}]
    elif where == "material":
        cfg["characters"] = [{"material": {bad: 1.0e5}}]
    elif where == "solver":
        cfg["solver"] = {bad: 1e-6}
    else:
        cfg["defaults"] = {bad: 0.1}
    shot = write_shot(tmp_path / "shot.yaml", **cfg)
    err = _run_cli_expecting(tmp_path, capsys, shot, 2, "shot.yaml", bad, f"'{suggestion}'")
    assert "did you mean" in err


def test_bad_config_values_are_named(tmp_path, capsys):
    src = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    for key, material in [("youngs_modulus", {"youngs_modulus": "soft"}),
                          ("poisson_ratio", {"poisson_ratio": 0.5}),
                          ("model", {"model": "arapp"})]:
        shot = write_shot(tmp_path / "shot.yaml", input=src, output=tmp_path / "out" / "o.usdc",
                          characters=[{"material": material}])
        _run_cli_expecting(tmp_path, capsys, shot, 2, "shot.yaml", key)


def _point_cache_stage(path: Path, motion, n_frames=12, mesh=None, prim="/World/Blob",
                       edit=None, meters_per_unit=1.0, scale=1.0, parent_xform=None,
                       up_axis="Y") -> np.ndarray:
    """A point-cached mesh (no skeleton) at ``prim``: ``motion(V, frame) -> points`` for
    frames 1..n, times ``scale``; ``edit(frame, points) -> points`` may corrupt a frame;
    ``parent_xform(xformable)`` may author a transform on the mesh's parent. Returns the
    rest points (before ``scale``)."""
    m = mesh if mesh is not None else trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    V, F = np.asarray(m.vertices, dtype=float), np.asarray(m.faces)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    UsdGeom.SetStageUpAxis(stage, up_axis)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(n_frames)
    stage.SetTimeCodesPerSecond(24)
    root = UsdGeom.Xform.Define(stage, Sdf.Path(prim).GetParentPath())
    if parent_xform is not None:
        parent_xform(root)
    stage.SetDefaultPrim(root.GetPrim())
    mesh_prim = UsdGeom.Mesh.Define(stage, prim)
    mesh_prim.CreateFaceVertexCountsAttr([3] * len(F))
    mesh_prim.CreateFaceVertexIndicesAttr(F.ravel().tolist())
    attr = mesh_prim.CreatePointsAttr()
    for f in range(1, n_frames + 1):
        P = motion(V, f) * scale
        if edit is not None:
            P = edit(f, P)
        attr.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(P, dtype=np.float32)), f)
    stage.GetRootLayer().Save()
    return V


HANDLES = [{"position": [0.0, 0.5, 0.0], "radius": 0.15},
           {"position": [0.0, -0.5, 0.0], "radius": 0.15}]


def _still(V, f):
    return V


def _bad_cache_shot(tmp_path, edit):
    cache = tmp_path / "caches" / "blob.usda"
    cache.parent.mkdir()
    _point_cache_stage(cache, lambda V, f: V + [0.05 * f, 0, 0], edit=edit)
    digest = sha256(cache)
    shot = write_shot(tmp_path / "shot.yaml", input=cache, output=tmp_path / "out" / "o.usdc",
                      characters=[{"prim": "/World/Blob", "handles": HANDLES}])
    return cache, digest, shot


def test_point_count_that_changes_over_time(tmp_path, capsys):
    cache, digest, shot = _bad_cache_shot(tmp_path, lambda f, P: P[:-1] if f == 7 else P)
    err = _run_cli_expecting(tmp_path, capsys, shot, 2, str(cache), "/World/Blob")
    assert "7" in err and "point count" in err
    assert sha256(cache) == digest


def test_nan_points_in_a_point_cache(tmp_path, capsys):
    def nan_at_frame_4(f, P):
        if f == 4:
            P = P.copy()
            P[10, 1] = np.nan
        return P

    cache, digest, shot = _bad_cache_shot(tmp_path, nan_at_frame_4)
    err = _run_cli_expecting(tmp_path, capsys, shot, 2, str(cache), "/World/Blob")
    assert "frame 4" in err and "NaN" in err
    assert sha256(cache) == digest


def _sphere_copy(tmp_path) -> Path:
    src = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json").parent
    dst = tmp_path / "scene"
    shutil.copytree(src, dst)
    return dst


def test_reference_weights_with_the_wrong_row_count(tmp_path, capsys):
    d = _sphere_copy(tmp_path)
    tokens = (d / "sphere.dmat").read_text().split()
    cols, rows = int(tokens[0]), int(tokens[1])
    W = np.array(tokens[2:], dtype=float).reshape(cols, rows)[:, :-1]  # one vertex short
    values = "\n".join("%.17g" % w for w in W.ravel())
    (d / "sphere.dmat").write_text(f"{cols} {rows - 1}\n{values}\n")
    shot = write_shot(tmp_path / "shot.yaml", input=d / "sphere.json",
                      output=tmp_path / "out" / "o.usdc")
    err = _run_cli_expecting(tmp_path, capsys, shot, 2, "sphere.dmat")
    assert str(rows - 1) in err and str(rows) in err, "the message should give both counts"


def test_reference_animation_with_nan(tmp_path, capsys):
    d = _sphere_copy(tmp_path)
    lines = (d / "sphere_anim.txt").read_text().splitlines()
    fields = lines[20].split()
    fields[0] = "nan"
    lines[20] = "\t".join(fields)
    (d / "sphere_anim.txt").write_text("\n".join(lines) + "\n")
    shot = write_shot(tmp_path / "shot.yaml", input=d / "sphere.json",
                      output=tmp_path / "out" / "o.usdc")
    _run_cli_expecting(tmp_path, capsys, shot, 2, "sphere_anim.txt")


def test_frames_outside_the_input(tmp_path, capsys):
    src = require_asset("usd-wg", "RiggedSimple", "RiggedSimple.usdz")
    shot = write_shot(tmp_path / "shot.yaml", input=src, output=tmp_path / "out" / "o.usdc",
                      frames=[40, 80])
    _run_cli_expecting(tmp_path, capsys, shot, 2, "shot.yaml", "frames")
    scene = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    shot = write_shot(tmp_path / "shot.yaml", input=scene, output=tmp_path / "out" / "o.usdc",
                      frames=[10, 30])
    _run_cli_expecting(tmp_path, capsys, shot, 2, "shot.yaml", "frames")


def test_output_over_the_input_is_refused(tmp_path, capsys):
    cache = tmp_path / "blob.usdc"
    _point_cache_stage(cache, lambda V, f: V + [0.05 * f, 0, 0])
    digest = sha256(cache)
    shot = write_shot(tmp_path / "shot.yaml", input=cache, output=cache,
                      characters=[{"prim": "/World/Blob", "handles": HANDLES}])
    rc = cli_main(["run", str(shot), "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and "input" in err, err
    assert sha256(cache) == digest
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blob.usdc", "shot.yaml"]


# ------------------------------------------------------------------------------------------
# 6. A point cache driven by a handle rig
# ------------------------------------------------------------------------------------------


def _rotation(t):
    return Rotation.from_rotvec([0.0, 1.2 * t * t, 0.4 * t]).as_matrix()


def _rigid(V, f):
    t = (f - 1) / 11
    return V @ _rotation(t).T + np.array([0.8 * t * t, 0.3 * t, 0.0])


def _translate(V, f):
    t = (f - 1) / 11
    return V + np.array([0.8 * t * t, 0.3 * t, -0.2 * t ** 3])


def _squash(V, f):
    t = (f - 1) / 11
    s = 1.0 + 0.5 * np.sin(3.0 * t)
    return V * np.array([1 / np.sqrt(s), s, 1 / np.sqrt(s)]) + np.array([2.0 * t * t, 0, 0])


def _point_cache_shot(tmp_path, motion, handles=HANDLES, stage_args=None, **char):
    cache = tmp_path / "caches" / "blob.usda"
    cache.parent.mkdir(parents=True)
    rest = _point_cache_stage(cache, motion, **(stage_args or {}))
    digest = sha256(cache)
    out = tmp_path / "out" / "blob_secondary.usdc"
    character = {"prim": "/World/Blob", "handles": handles,
                 "material": {"model": "arap", "youngs_modulus": 1.0e4,
                              "poisson_ratio": 0.4, "density": 1000},
                 "sim_mesh": {"type": "voxel", "resolution": 8}} | char
    rep = run(write_shot(tmp_path / "shot.yaml", input=cache, output=out,
                         characters=[character]))
    assert sha256(cache) == digest, "the point cache was modified"
    check_report(rep, out, 12, frames=[1, 12])
    (c,) = rep["characters"]
    assert c["prim"] == "/World/Blob"
    check_simulated(c, hi=1.0)
    return cache, out, rest, c


def test_point_cache_with_handles_runs_and_composes(tmp_path):
    cache, out, rest, c = _point_cache_shot(tmp_path, _squash)
    assert max(c["secondary_displacement"]) > 1e-3, "a squashing blob jiggles"
    stage = Usd.Stage.Open(str(out))
    layer = stage.GetRootLayer()
    assert [(out.parent / s).resolve() for s in layer.subLayerPaths] == [cache.resolve()]
    assert points_samples(stage, "/World/Blob") == [float(f) for f in range(1, 13)]
    # the points are the cache's plus the reported secondary motion
    got = usd.read_points(out, "/World/Blob", range(1, 13))
    want = usd.read_points(cache, "/World/Blob", range(1, 13))
    size = np.linalg.norm(rest.max(0) - rest.min(0))
    d = np.linalg.norm(got - want, axis=2).max(axis=1) / size
    np.testing.assert_allclose(d, c["secondary_displacement"], rtol=1e-3, atol=1e-6)


def test_point_cache_handles_by_vertex_indices(tmp_path):
    _, _, _, c = _point_cache_shot(tmp_path, _squash, handles=[{"vertices": [0, 1, 2]},
                                                               {"vertices": [40, 41]}])
    assert max(c["secondary_displacement"]) > 1e-4


# A rigid motion of the cache lies in the span of the handle rig (affine handles with
# weights summing to one), so without momentum leaking the complementary motion is zero.
# (With leaking the constraint is J^T M Phi u_c = 0, and a rigid acceleration does make
# the inside jiggle: that is what leaking is for.)
NO_LEAK = {"momentum_leaking": False}


def test_point_cache_translated_from_rest_has_no_secondary_motion(tmp_path):
    _, _, _, c = _point_cache_shot(tmp_path, _translate, **NO_LEAK)
    assert max(c["secondary_displacement"]) < 1e-6


def test_point_cache_moved_rigidly_from_rest_has_no_secondary_motion(tmp_path):
    """(An inverse-distance interpolation of the cache onto the sim vertices once gave 3%
    secondary motion here: it reproduces translations, not rotations.)"""
    _, _, _, c = _point_cache_shot(tmp_path, _rigid, **NO_LEAK)
    assert max(c["secondary_displacement"]) < 1e-6


def _jittered_icosphere(seed=7, amount=0.01):
    """An icosphere with its vertices moved a little at random (no symmetric ties)."""
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    V = m.vertices + amount * np.random.default_rng(seed).standard_normal(m.vertices.shape)
    return trimesh.Trimesh(V, m.faces, process=False)


def _metres_and_centimetres(tmp_path, mesh):
    _, _, _, m = _point_cache_shot(tmp_path / "m", _squash, stage_args={"mesh": mesh})
    cm_handles = [{"position": [100 * x for x in h["position"]], "radius": 100 * h["radius"]}
                  for h in HANDLES]
    _, out, _, cm = _point_cache_shot(tmp_path / "cm", _squash, handles=cm_handles,
                                      stage_args={"mesh": mesh, "meters_per_unit": 0.01,
                                                  "scale": 100.0})
    assert UsdGeom.GetStageMetersPerUnit(Usd.Stage.Open(str(out))) == 0.01
    assert max(m["secondary_displacement"]) > 1e-3
    return m, cm


def test_point_cache_in_centimetres_gives_the_same_motion(tmp_path):
    """The same blob in metres and in centimetres (metersPerUnit 0.01, handles in cm):
    the simulation is done in metres, so the relative secondary motion is the same."""
    m, cm = _metres_and_centimetres(tmp_path, _jittered_icosphere())
    np.testing.assert_allclose(cm["secondary_displacement"], m["secondary_displacement"],
                               rtol=1e-3, atol=1e-6)


def test_point_cache_result_does_not_depend_on_float_rounding_of_the_input(tmp_path):
    """The symmetric icosphere in m and in cm: the float32 rounding of the cache must not
    change the result (nearest-neighbour interpolation with ties once changed it by 1-2%)."""
    m, cm = _metres_and_centimetres(tmp_path, trimesh.creation.icosphere(subdivisions=2,
                                                                          radius=0.5))
    np.testing.assert_allclose(cm["secondary_displacement"], m["secondary_displacement"],
                               rtol=1e-3, atol=1e-6)


def _tilted_parent(xf):
    xf.AddTranslateOp().Set((1.0, 2.0, -3.0))
    xf.AddRotateXYZOp().Set((30.0, 45.0, 10.0))
    xf.AddScaleOp().Set((2.0, 1.0, 0.5))


def _tilted_handles():
    """HANDLES (on the blob's poles in its local space) in world space under the parent."""
    stage = Usd.Stage.CreateInMemory()
    xf = UsdGeom.Xform.Define(stage, "/P")
    _tilted_parent(xf)
    M = np.array(xf.ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
    return [{"position": (np.r_[h["position"], 1.0] @ M)[:3].tolist(), "radius": h["radius"]}
            for h in HANDLES]


def test_point_cache_under_a_transform(tmp_path):
    """A cache below a translated, rotated and non-uniformly scaled parent (handles in
    world space): the written local points are the cache's plus the reported secondary
    motion in world space."""
    cache, out, _, c = _point_cache_shot(tmp_path, _squash, handles=_tilted_handles(),
                                         stage_args={"parent_xform": _tilted_parent})
    assert max(c["secondary_displacement"]) > 1e-3
    (ch,), _ = usd.read_characters(cache, prims=["/World/Blob"])
    world = to_world(usd.read_points(out, "/World/Blob", ch.frames), ch.mesh_to_world)
    d = np.linalg.norm(world - ch.primary_points, axis=2).max(axis=1) / ch.extent_diagonal
    np.testing.assert_allclose(d, c["secondary_displacement"], rtol=1e-3, atol=1e-6)


def test_point_cache_translated_under_a_transform_has_no_secondary_motion(tmp_path):
    _, _, _, c = _point_cache_shot(tmp_path, _translate, handles=_tilted_handles(),
                                   stage_args={"parent_xform": _tilted_parent}, **NO_LEAK)
    assert max(c["secondary_displacement"]) < 1e-6


def test_a_point_cache_in_a_subspace_runs_the_fast_path_from_its_displacements(tmp_path):
    """A point cache has no skinning transforms: the subspace's fast path takes the
    cache's displacement (squashing: outside the handles' affine span, so the solver's
    O(n q) route), and the points written are still the cache's plus the reported
    secondary motion."""
    cache, out, rest, c = _point_cache_shot(
        tmp_path, _squash, subspace={"modes": 4, "clusters": 20})
    assert c["subspace"]["modes"] == 4 and max(c["secondary_displacement"]) > 1e-3
    assert max(c["constraint_residual"]) < 1e-8
    assert [i for i, v in enumerate(c["inverted_elements"]) if v is not None] == [9, 11]
    got = usd.read_points(out, "/World/Blob", range(1, 13))
    want = usd.read_points(cache, "/World/Blob", range(1, 13))
    size = np.linalg.norm(rest.max(0) - rest.min(0))
    d = np.linalg.norm(got - want, axis=2).max(axis=1) / size
    np.testing.assert_allclose(d, c["secondary_displacement"], rtol=1e-3, atol=1e-6)
