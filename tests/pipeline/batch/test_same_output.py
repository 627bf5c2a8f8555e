"""Two shots and one output (issue 16, defect 3), on real worker processes: within a batch
the first shot in the batch's order runs and every later one that writes the same output
fails without running, as docs/config.md and docs/batch.md say (and ``check`` says the
same); an output that another run is writing (its lock held by a live process) fails
its shot with the holder's name, the other shots run, and a rerun once the holder is
gone takes the lock over."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.output.lock import lock_path
from pipeline.output.report import report_path

from .helpers import demo_cache, sha, shot_data, temporaries, write_yaml


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return demo_cache(tmp_path_factory.mktemp("same_output"))


def _entries(summary: Path) -> dict:
    return {Path(e["shot"]).name: e for e in json.loads(summary.read_text())["shots"]}


def test_the_first_of_two_shots_with_one_output_runs_and_the_second_fails(tmp_path, cache,
                                                                         capsys):
    write_yaml(tmp_path / "a.yaml", shot_data(cache, "out/same.usdc", frames=(1, 3)))
    write_yaml(tmp_path / "b.yaml", shot_data(cache, "out/same.usdc", frames=(1, 4)))
    batch = write_yaml(tmp_path / "night.yaml", {"shots": ["a.yaml", "b.yaml"]})
    out = tmp_path / "out" / "same.usdc"

    assert main(["batch", str(batch), "--workers", "2", "-q"]) == 1
    shots = _entries(tmp_path / "night.summary.json")
    assert shots["a.yaml"]["status"] == "ok"
    assert shots["b.yaml"]["status"] == "failed"
    assert f"{out} is also the output of a.yaml" in shots["b.yaml"]["message"]
    report = json.loads(report_path(out).read_text())
    assert report["shot"] == "a" and report["frames"] == [1.0, 3.0]
    assert report["cache_sha256"] == sha(out)
    assert not lock_path(out).exists() and temporaries(tmp_path) == []

    capsys.readouterr()
    assert main(["check", str(batch)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert any(line.startswith("ok     a.yaml") for line in lines)
    assert any(line.startswith("FAILED b.yaml") and "also the output of a.yaml" in line
               for line in lines)


def test_an_output_another_run_is_writing_fails_its_shot_and_the_rest_run(tmp_path, cache):
    write_yaml(tmp_path / "x.yaml", shot_data(cache, "out/x.usdc", frames=(1, 3)))
    write_yaml(tmp_path / "y.yaml", shot_data(cache, "out/y.usdc", frames=(1, 3)))
    batch = write_yaml(tmp_path / "night.yaml", {"shots": ["x.yaml", "y.yaml"]})
    x = tmp_path / "out" / "x.usdc"
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    try:
        lock = lock_path(x)
        lock.parent.mkdir(parents=True)
        record = {"host": socket.gethostname(), "pid": holder.pid,
                  "started": "2026-12-23T21:00:00+00:00", "command": "secondary run x.yaml",
                  "token": "1" * 16}
        lock.write_text(json.dumps(record))

        assert main(["batch", str(batch), "--workers", "2", "-q"]) == 1
        shots = _entries(tmp_path / "night.summary.json")
        assert shots["y.yaml"]["status"] == "ok"
        assert shots["x.yaml"]["status"] == "failed"
        message = shots["x.yaml"]["message"]
        assert "another run is writing this output" in message
        assert f"process {holder.pid}" in message and str(lock) in message
        assert shots["x.yaml"].get("attempts", 1) == 1     # refused, not retried
        assert not x.exists() and json.loads(lock.read_text()) == record
    finally:
        holder.kill()
        holder.wait()

    assert main(["batch", str(batch), "-q"]) == 0          # the holder is gone
    shots = _entries(tmp_path / "night.summary.json")
    assert shots["x.yaml"]["status"] == "ok" and shots["y.yaml"]["status"] == "skipped"
    assert x.is_file() and not lock_path(x).exists() and temporaries(tmp_path) == []
