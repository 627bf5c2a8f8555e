"""The fast path of a subspace in a shot (pipeline.shot.fast_path): the points it writes
equal the reduced solver's full-space route to float32 rounding, on a UsdSkel character
(skinning transforms as the rig's parameters) and a reference scene (its handles); the
report marks the frames whose inverted elements were not counted; a stopped shot resumes
from its checkpoint of reduced coordinates to the same bytes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline import usd
from pipeline.config.shot import shot_from_dict
from pipeline.output.checkpoint import checkpoint_path
from pipeline.output.report import report_path
from pipeline.output.signals import Terminated
from pipeline.shot import simulate as simulate_module
from pipeline.shot.run import run_shot
from secondary.subspace import ReducedSolver
from tests.conftest import require_asset
from tests.pipeline.batch.helpers import PRIM, demo_cache, sha, shot_data

#: fast path against the full-space route, relative to the largest secondary motion:
#: the float32 map and the float32 points both round at about 1e-7 of the body
POINTS_RTOL = 1e-4


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return demo_cache(tmp_path_factory.mktemp("fast"))


def _demo_shot(tmp_path, cache, name="o", **extra):
    data = shot_data(cache, f"out/{name}.usdc", frames=(1, 24), resolution=6)
    data["characters"][0]["subspace"] = {"modes": 4, "clusters": 20}
    return shot_from_dict(data | extra, tmp_path / f"{name}.yaml")


def _points(path, prim):
    stage = usd.open_stage(path)
    attr = stage.GetPrimAtPath(prim).GetAttribute("points")
    return np.array([np.asarray(attr.Get(t)) for t in attr.GetTimeSamples()])


def _full_route(monkeypatch):
    """Make ``simulate`` take the general loop (ReducedSolver.step, u_c in full space)."""
    monkeypatch.setattr(simulate_module, "uses_fast_path", lambda solver: False)


def test_a_skel_characters_fast_path_writes_the_full_routes_points(tmp_path, cache,
                                                                     monkeypatch):
    fast = _demo_shot(tmp_path, cache, "fast")
    rep = run_shot(fast)
    with monkeypatch.context() as m:
        _full_route(m)
        slow = _demo_shot(tmp_path, cache, "slow")
        rep_slow = run_shot(slow)
    a, b = _points(fast.output, PRIM), _points(slow.output, PRIM)
    c, d = rep["characters"][0], rep_slow["characters"][0]
    size = np.linalg.norm(np.ptp(b[0], axis=0))
    motion = max(d["secondary_displacement"]) * size  # the largest secondary motion
    assert motion > 1e-3 * size
    assert np.max(np.abs(a - b)) <= POINTS_RTOL * motion
    assert c["newton_iterations"] == d["newton_iterations"]
    assert np.allclose(c["constraint_residual"], d["constraint_residual"], rtol=1e-6, atol=1e-18)
    assert np.allclose(c["secondary_displacement"], d["secondary_displacement"], rtol=1e-5)
    # inverted elements: counted on every tenth frame and the last, null on the others
    counted = [i for i, v in enumerate(c["inverted_elements"]) if v is not None]
    assert counted == [9, 19, 23]
    assert all(isinstance(v, int) for v in d["inverted_elements"])


def test_a_reference_scenes_fast_path_writes_the_full_routes_points(tmp_path, monkeypatch):
    sphere = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")

    def shot(name):
        return shot_from_dict({"input": str(sphere), "output": str(tmp_path / f"{name}.usdc"),
                               "frames": [0, 11],
                               "characters": [{"subspace": {"modes": 6, "clusters": 40}}]},
                              tmp_path / f"{name}.yaml")

    run_shot(shot("fast"))
    with monkeypatch.context() as m:
        _full_route(m)
        run_shot(shot("slow"))
    stage = usd.open_stage(tmp_path / "fast.usdc")
    path = next(p.GetPath() for p in stage.Traverse() if p.GetTypeName() == "Mesh")
    a, b = _points(tmp_path / "fast.usdc", path), _points(tmp_path / "slow.usdc", path)
    assert a.shape == b.shape == (12,) + a.shape[1:]
    assert np.max(np.abs(a - b)) <= POINTS_RTOL * np.ptp(b)


def test_a_stopped_subspace_shot_resumes_to_the_same_bytes(tmp_path, cache, monkeypatch):
    shot = _demo_shot(tmp_path, cache).with_overrides(checkpoint_every=4)
    want_report = run_shot(shot)
    want = sha(shot.output)
    real, n = ReducedSolver.advance, [0]

    def advance(self, u_r=None, rig_params=None):
        n[0] += 1
        if n[0] == 11:  # in frame 11: saved after frame 8
            raise Terminated("terminated by signal SIGTERM")
        return real(self, u_r, rig_params)

    with monkeypatch.context() as m:
        m.setattr(ReducedSolver, "advance", advance)
        with pytest.raises(Terminated):
            run_shot(shot)
    saved = sorted(checkpoint_path(shot.output).glob("*.npy"))
    assert np.load(saved[0]).shape[1:] == (16, 3)  # reduced coordinates, not sim vertices
    report = run_shot(shot)
    assert report["checkpoint"]["resumed_at"] == 9.0
    assert sha(shot.output) == want
    for key in ("newton_iterations", "constraint_residual", "secondary_displacement",
                "inverted_elements", "reduced_change", "converged"):
        assert report["characters"][0][key] == want_report["characters"][0][key], key
    on_disk = json.loads(report_path(shot.output).read_text())
    assert len(on_disk["characters"][0]["ms_per_frame"]) == 24
