"""Contact from a shot's config (issue 19): a point-cached bar whose middle drops onto a
floor (the ground plane, or a floor mesh as a collider), the config's refusals, bad
collider prims (exit 2 naming the prim), and no ``contact`` key: the same points."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, Vt

pytest.importorskip("ipctk")

from pipeline.cli import main as cli_main
from pipeline.config.shot import load_shot
from pipeline.shot.run import run_shot
from tests.conftest import write_shot

DROP, FLOOR, FRAMES = 0.5, -0.7535, 12


def _bar_surface(nx=24, ny=4, nz=4, L=3.0, w=0.5):
    """A box surface (points, quads) subdivided into a grid, along x."""
    import trimesh
    box = trimesh.creation.box(extents=(L, w, w))
    box = box.subdivide().subdivide().subdivide()
    V = np.asarray(box.vertices) + np.array([L / 2, 0.0, 0.0])
    return V, np.asarray(box.faces)


def _drop(V, f):
    """The rig's motion: a middle handle drops by DROP over 0.25 s (piecewise linear
    weights along x, as three handles)."""
    s = min(f / 24.0 / 0.25, 1.0)
    y = -DROP * np.sin(0.5 * np.pi * s) ** 2
    x = V[:, 0] / 3.0
    w1 = np.clip(1.0 - np.abs(3.0 * x - 1.5) * 2 / 1.5 + 0.0, 0, 1)
    w0 = np.clip(1.0 - 3.0 * x, 0, 1)
    w2 = np.clip(3.0 * x - 2.0, 0, 1)
    w1 = 1.0 - w0 - w2
    out = V.copy()
    out[:, 1] += w1 * y
    return out


def _stage(path, floor_points=None, nan_floor=False, cube=False):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(FRAMES)
    stage.SetTimeCodesPerSecond(24)
    V, F = _bar_surface()
    m = UsdGeom.Mesh.Define(stage, "/World/Bar")
    m.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(F)))
    m.CreateFaceVertexIndicesAttr(Vt.IntArray(F.ravel().tolist()))
    pts = m.CreatePointsAttr()
    for f in range(1, FRAMES + 1):
        pts.Set(Vt.Vec3fArray.FromNumpy(_drop(V, f).astype(np.float32)), f)
    fl = UsdGeom.Mesh.Define(stage, "/World/Floor")
    P = np.array([[-1, FLOOR, -2], [4, FLOOR, -2], [4, FLOOR, 2], [-1, FLOOR, 2]], float)
    if nan_floor:
        P[0, 1] = np.nan
    fl.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(P.astype(np.float32)))
    fl.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    fl.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 3, 2, 1]))
    UsdGeom.Xform.Define(stage, "/World/Group")
    stage.GetRootLayer().Save()
    return path


def _shot(tmp_path, contact=None, name="shot", **stage_kw):
    stage = _stage(tmp_path / f"{name}_anim.usda", **stage_kw)
    char = {"prim": "/World/Bar", "rig": "handles",
            "handles": [{"position": [0.0, 0.0, 0.0], "radius": 0.3},
                        {"position": [1.5, 0.0, 0.0], "radius": 0.3},
                        {"position": [3.0, 0.0, 0.0], "radius": 0.3}],
            "material": {"youngs_modulus": 1.0e4, "poisson_ratio": 0.4},
            "momentum_leaking": False, "integrator": "bdf2",
            "sim_mesh": {"type": "voxel", "resolution": 12}}
    if contact is not None:
        char["contact"] = contact
    return write_shot(tmp_path / f"{name}.yaml", input=stage,
                      output=tmp_path / f"{name}_out.usda", characters=[char])


def _lowest(out, prim="/World/Bar"):
    st = Usd.Stage.Open(str(out))
    a = UsdGeom.Mesh(st.GetPrimAtPath(prim)).GetPointsAttr()
    return np.array([np.asarray(a.Get(t))[:, 1].min() for t in a.GetTimeSamples()])


@pytest.mark.parametrize("contact", [{"ground": {"height": FLOOR}, "distance": 0.002},
                                     {"colliders": ["/World/Floor"], "distance": 0.002}])
def test_the_bar_never_passes_through_the_floor(tmp_path, contact):
    plain = run_shot(load_shot(_shot(tmp_path, name="plain")))
    low0 = _lowest(tmp_path / "plain_out.usda")
    assert low0.min() < FLOOR - 0.002  # without contact the flesh dips through
    rep = run_shot(load_shot(_shot(tmp_path, contact)))
    low = _lowest(tmp_path / "shot_out.usda")
    assert np.all(low > FLOOR - 1e-6)  # float32 rounding of the written points
    c = rep["characters"][0]
    assert all(c["converged"])
    per = c["contact"]
    assert per["surface"] == "render" and len(per["active_pairs"]) == FRAMES
    assert max(per["active_pairs"]) > 0
    assert min(d for d in per["min_distance"] if d is not None) > 0
    assert "ipctk" in rep["versions"]
    assert "contact" not in plain["characters"][0]


@pytest.mark.parametrize("prim, words", [("/World/Nothing", "no such prim"),
                                         ("/World/Group", "not a mesh")])
def test_bad_collider_prims_exit_2_naming_the_prim(tmp_path, capsys, prim, words):
    shot = _shot(tmp_path, {"colliders": [prim]})
    assert cli_main(["check", str(shot)]) == 2
    err = capsys.readouterr().err
    assert prim in err and words in err


def test_a_collider_with_nan_points_exits_2_naming_it(tmp_path, capsys):
    shot = _shot(tmp_path, {"colliders": ["/World/Floor"]}, nan_floor=True)
    assert cli_main(["run", str(shot)]) == 2
    assert "/World/Floor" in capsys.readouterr().err


def test_contact_with_a_subspace_is_refused_naming_both(tmp_path, capsys):
    import yaml
    shot = _shot(tmp_path, {"ground": {"height": FLOOR}})
    data = yaml.safe_load(shot.read_text())
    data["characters"][0]["subspace"] = {"modes": 4, "clusters": 10}
    shot.write_text(yaml.safe_dump(data))
    assert cli_main(["check", str(shot)]) == 2
    err = capsys.readouterr().err
    assert "contact" in err and "subspace" in err


def test_unknown_contact_key_suggests_the_nearest(tmp_path, capsys):
    shot = _shot(tmp_path, {"distanse": 0.01})
    assert cli_main(["check", str(shot)]) == 2
    assert "distance" in capsys.readouterr().err


def test_check_warns_where_the_rig_only_motion_is_below_the_ground(tmp_path, capsys):
    shot = _shot(tmp_path, {"ground": {"height": -0.6}})  # the rig dips to -0.75
    assert cli_main(["check", str(shot)]) == 0
    out = capsys.readouterr().out
    assert "below the ground" in out


def test_bench_of_a_contact_shot_gives_its_cost_with_and_without(tmp_path):
    """`secondary bench` on a shot with contact: the full-space rows (no contact) and
    contact's cost, the shot as `secondary run` runs it with and without its contact."""
    shot = _shot(tmp_path, {"ground": {"height": FLOOR}, "distance": 0.002})
    out = tmp_path / "results"
    assert cli_main(["bench", str(shot), "--frames", "6", "--subspace-type", "none",
                 "--tolerances", "none", "--no-anatomy", "--out", str(out)]) == 0
    data = json.loads((out / "bench_shot.json").read_text())
    c = data["contact"]
    assert c["frames"] == [1.0, 6.0]
    (w,), (wo,) = c["with"], c["without"]
    assert w["character"] == wo["character"] == "/World/Bar"
    assert w["frames"] == wo["frames"] == 6
    assert "contact_ms" in w and "contact_ms" not in wo
    assert w["contact_ms"] > 0.0 and w["active_pairs_max"] >= 0
    assert c["ratio"] == w["ms_per_frame"] / wo["ms_per_frame"] > 0.0
    assert not (tmp_path / "shot_out.usda").exists()  # nothing written where the shot writes
