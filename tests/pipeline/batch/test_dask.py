"""``secondary batch --backend dask`` on a LocalCluster of real worker processes: four
shots, the same bytes as a run in this process, and a worker killed mid-shot recovered
by the scheduler's retry with the same bytes."""

from __future__ import annotations

import json
import threading

import pytest

pytest.importorskip("distributed")

from pipeline.batch import load_batch, run_batch  # noqa: E402
from pipeline.batch.config import load_batch_shot  # noqa: E402
from pipeline.output.checkpoint import checkpoint_path  # noqa: E402
from pipeline.output.report import report_path  # noqa: E402
from pipeline.shot.run import run_shot  # noqa: E402

from .helpers import demo_cache, sha, shot_data, temporaries, write_yaml  # noqa: E402
from .test_local import _kill_when_checkpointed  # noqa: E402


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return demo_cache(tmp_path_factory.mktemp("dask"))


def _reference(batch, shot_file):
    """The shot run uninterrupted in this process: its bytes; the output is removed."""
    shot = load_batch_shot(load_batch(batch), shot_file)
    run_shot(shot)
    want = sha(shot.output)
    shot.output.unlink()
    report_path(shot.output).unlink()
    return shot, want


def test_four_shots_on_a_local_cluster(tmp_path, cache):
    files = [write_yaml(tmp_path / f"sh{i}.yaml", shot_data(cache, f"out/sh{i}.usdc",
                                                            frames=(1, 3 + i)))
             for i in range(1, 5)]
    write_yaml(tmp_path / "bad.yaml", {"input": str(cache)})
    batch = write_yaml(tmp_path / "night.yaml", {"shots": ["sh*.yaml", "bad.yaml"],
                                                 "checkpoint_every": 2})
    shot, want = _reference(batch, files[1])
    o = run_batch(batch, backend="dask", workers=2, quiet=True)
    data = json.loads(o.path.read_text())
    assert data["backend"] == "dask" and data["counts"] == {"ok": 4, "failed": 1, "skipped": 0}
    bad = data["shots"][-1]
    assert bad["status"] == "failed" and "missing required key 'output'" in bad["message"]
    assert sha(shot.output) == want          # the same bytes as in this process
    for e in data["shots"][:4]:
        assert "ok in" in open(e["log"]).read()
    again = run_batch(batch, backend="dask", workers=2, quiet=True)
    assert again.summary["counts"] == {"ok": 0, "failed": 1, "skipped": 4}

    # a running cluster, given by its address: only the changed shot runs
    from distributed import LocalCluster

    write_yaml(files[0], shot_data(cache, "out/sh1.usdc", frames=(1, 5)))
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        third = run_batch(batch, backend="dask", scheduler=cluster.scheduler_address,
                          quiet=True)
    assert third.summary["counts"] == {"ok": 1, "failed": 1, "skipped": 3}
    assert third.summary["scheduler"] == cluster.scheduler_address
    assert third.summary["shots"][0]["frames"] == [1.0, 5.0]


@pytest.mark.slow
def test_a_killed_dask_worker_is_recovered_with_the_same_bytes(tmp_path, cache):
    shot_file = write_yaml(tmp_path / "long.yaml", shot_data(cache, "out/long.usdc",
                                                             frames=(1, 40), resolution=6))
    batch = write_yaml(tmp_path / "b.yaml", {"shots": ["long.yaml"], "checkpoint_every": 8})
    shot, want = _reference(batch, shot_file)
    outcome = {}
    t = threading.Thread(target=lambda: outcome.update(
        o=run_batch(batch, backend="dask", workers=2, quiet=True)))
    t.start()
    log = tmp_path / "b.logs" / "long.log"
    _kill_when_checkpointed(shot.output, log, t.is_alive)
    t.join(180)
    (e,) = outcome["o"].summary["shots"]
    assert e["status"] == "ok", e
    assert "resumed from the checkpoint" in e["message"]
    assert log.read_text().count("=== long.yaml: attempt") == 2
    assert sha(shot.output) == want
    assert not checkpoint_path(shot.output).exists() and temporaries(tmp_path) == []
