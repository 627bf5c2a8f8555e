"""Checkpoints of a shot (pipeline.output.checkpoint through pipeline.shot.run.run_shot): a run
stopped mid-shot resumes to the same bytes as an uninterrupted run with the same
``checkpoint_every``, ``--frames 1:8`` then ``--frames 9:16`` equals ``--frames 1:16``,
the stop leaves no temporary file and the previous output as it was, and the checkpoint
goes once the shot is complete."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.output.checkpoint import checkpoint_path
from pipeline.cli import main
from pipeline.config.shot import shot_from_dict
from pipeline.output.report import report_path
from pipeline.shot.run import run_shot
from pipeline.output.signals import Terminated
from secondary.solver import Solver
from tests.conftest import require_asset
from tests.pipeline.output.test_signals import wrapped_in_kernel

from tests.pipeline.batch.helpers import demo_cache, sha, shot_data, temporaries, write_yaml


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return demo_cache(tmp_path_factory.mktemp("ckpt"))


def _shot(tmp_path, cache, every=4, frames=None, **extra):
    data = shot_data(cache, "out/o.usdc", frames=(1, 16), **extra)
    return shot_from_dict(data, tmp_path / "shot.yaml").with_overrides(
        frames=frames, checkpoint_every=every)


def _stop_at(monkeypatch, call, in_kernel=False):
    """Solver.step raises Terminated (as SIGTERM would) at its ``call``-th call; with
    ``in_kernel`` wrapped in SystemErrors, as a compiled kernel's call gives it."""
    real, n = Solver.step, [0]

    def step(self, u_r):
        n[0] += 1
        if n[0] == call:
            stop = Terminated("terminated by signal SIGTERM")
            raise wrapped_in_kernel(stop) if in_kernel else stop
        return real(self, u_r)

    monkeypatch.setattr(Solver, "step", step)


@pytest.mark.parametrize("integrator", ["backward_euler", "bdf2"])
def test_a_stopped_shot_resumes_to_the_same_bytes(tmp_path, cache, monkeypatch, integrator):
    shot = _shot(tmp_path, cache, defaults={"integrator": integrator})
    out = shot.output
    run_shot(shot)
    want, want_report = sha(out), json.loads(report_path(out).read_text())
    assert not checkpoint_path(out).exists()                 # removed: the shot is complete
    previous = (out.read_bytes(), report_path(out).read_bytes())

    _stop_at(monkeypatch, 11, in_kernel=integrator == "bdf2")  # frame 11: saved after 8
    with pytest.raises(Terminated):
        run_shot(shot)
    assert (out.read_bytes(), report_path(out).read_bytes()) == previous
    assert temporaries(tmp_path) == []
    assert (checkpoint_path(out) / "state.npz").is_file()
    monkeypatch.undo()

    report = run_shot(shot)
    assert report["checkpoint"]["resumed_at"] == 9.0
    assert sha(out) == want
    assert not checkpoint_path(out).exists()
    (a,), (b,) = want_report["characters"], report["characters"]
    for key in ("newton_iterations", "constraint_residual", "secondary_displacement",
                "factorizations", "converged"):
        assert a[key] == b[key], key
    assert report["cache_sha256"] == want == want_report["cache_sha256"]


def test_without_the_factorisation_rule_the_bytes_would_differ(tmp_path, cache):
    """The test above can fail: checkpoints change the bits (the factorisation is dropped
    at each save), so resuming without that rule would not reproduce them."""
    with_ck = _shot(tmp_path, cache)
    without = _shot(tmp_path, cache, every=None).with_overrides(output=tmp_path / "n.usdc")
    run_shot(with_ck)
    run_shot(without)
    from pipeline.compare.caches import compare_caches

    dev = compare_caches(with_ck.output, without.output).max_deviation
    assert 0 < dev < 1e-4  # round-off of the Newton tolerance, not zero


def test_frames_in_two_runs_equal_one_run(tmp_path, cache, capsys):
    shot = write_yaml(tmp_path / "shot.yaml", shot_data(cache, "out/o.usdc", frames=(1, 16)))
    out = tmp_path / "out" / "o.usdc"
    assert main(["run", str(shot), "--frames", "1:16", "--checkpoint-every", "4", "-q"]) == 0
    want = sha(out)
    out.unlink()
    assert main(["run", str(shot), "--frames", "1:8", "--checkpoint-every", "4", "-q"]) == 0
    assert checkpoint_path(out).is_dir()                     # kept: frames 9-16 remain
    assert json.loads(report_path(out).read_text())["frames"] == [1.0, 8.0]
    assert main(["run", str(shot), "--frames", "9:16", "--checkpoint-every", "4", "-q"]) == 0
    assert sha(out) == want
    rep = json.loads(report_path(out).read_text())
    assert rep["frames"] == [1.0, 16.0] and rep["checkpoint"]["resumed_at"] == 9.0
    assert not checkpoint_path(out).exists()


def test_a_checkpoint_of_another_config_is_ignored(tmp_path, cache, monkeypatch):
    shot = _shot(tmp_path, cache)
    _stop_at(monkeypatch, 7)
    with pytest.raises(Terminated):
        run_shot(shot)
    monkeypatch.undo()
    stiffer = _shot(tmp_path, cache, defaults={"material": {"youngs_modulus": 5.0e5}})
    report = run_shot(stiffer)
    assert report["checkpoint"]["resumed_at"] is None
    assert len(report["characters"][0]["ms_per_frame"]) == 16


def test_reference_scene_resumes_to_the_same_bytes(tmp_path, monkeypatch):
    sphere = require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")
    shot = shot_from_dict({"input": str(sphere), "output": str(tmp_path / "s.usdc"),
                           "frames": [0, 7]}, tmp_path / "s.yaml").with_overrides(
        checkpoint_every=3)
    run_shot(shot)
    want = sha(shot.output)
    shot.output.unlink()
    _stop_at(monkeypatch, 6)
    with pytest.raises(Terminated):
        run_shot(shot)
    monkeypatch.undo()
    assert not shot.output.exists() and temporaries(tmp_path) == []
    run_shot(shot)
    assert sha(shot.output) == want


def test_checkpoint_holds_only_new_frames_per_save(tmp_path, cache, monkeypatch):
    shot = _shot(tmp_path, cache)
    _stop_at(monkeypatch, 14)
    with pytest.raises(Terminated):
        run_shot(shot)
    chunks = sorted(p.name for p in checkpoint_path(shot.output).glob("*.npy"))
    assert chunks == ["c0_f000000.npy", "c0_f000004.npy", "c0_f000008.npy"]
    assert np.load(checkpoint_path(shot.output) / chunks[1]).shape[0] == 4
