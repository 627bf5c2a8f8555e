"""A damaged checkpoint never blocks its shot (issue 16, defect 2): an empty, truncated or
garbled ``state.npz`` or chunk, or a record of the wrong shape, is detected, said in the
log and in the report, discarded, and the shot simulated from the start to the bytes an
undamaged run writes."""

from __future__ import annotations

import json
import logging
import shutil

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.output.checkpoint import checkpoint_path
from pipeline.output.report import report_path

from tests.pipeline.batch.helpers import demo_cache, sha, shot_data, temporaries, write_yaml


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A shot, the checkpoint of its frames 1 to 8 (saved every 4), and the sha256 of an
    uninterrupted run of frames 1 to 12 with the same checkpoints."""
    folder = tmp_path_factory.mktemp("damaged")
    cache = demo_cache(folder)
    shot = write_yaml(folder / "shot.yaml", shot_data(cache, "out/o.usdc", frames=(1, 12)))
    out = folder / "out" / "o.usdc"
    assert main(["run", str(shot), "-q", "--checkpoint-every", "4"]) == 0
    whole = sha(out)
    assert main(["run", str(shot), "-q", "--checkpoint-every", "4", "--frames", "1:8"]) == 0
    keep = folder / "kept.checkpoint"
    shutil.copytree(checkpoint_path(out), keep)
    return shot, out, keep, whole


def _truncate(path, size):
    with open(path, "r+b") as f:
        f.truncate(size)


def _wrong_record(folder):
    """A whole state.npz of this shot's key whose record lacks a character's frames."""
    with np.load(folder / "state.npz") as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta["characters"] = [{"prim": c["prim"]} for c in meta["characters"]]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(folder / "state.npz", **arrays)


def _wrong_chunk(folder):
    """A chunk that reads but holds the wrong number of vertices."""
    np.save(folder / "c0_f000004.npy", np.zeros((4, 5, 3)))


DAMAGE = {
    "empty state": lambda d: (d / "state.npz").write_bytes(b""),
    "truncated state": lambda d: _truncate(d / "state.npz", 300),
    "garbled state": lambda d: (d / "state.npz").write_bytes(b"\x80\x04garbage" * 50),
    "record without frames": _wrong_record,
    "empty chunk": lambda d: (d / "c0_f000004.npy").write_bytes(b""),
    "truncated chunk": lambda d: _truncate(d / "c0_f000004.npy", 100),
    "chunk of the wrong shape": _wrong_chunk,
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_checkpoint_is_reported_discarded_and_the_shot_starts_over(
        saved, damage, caplog, capsys):
    shot, out, keep, whole = saved
    ck = checkpoint_path(out)
    shutil.rmtree(ck, ignore_errors=True)
    shutil.copytree(keep, ck)
    DAMAGE[damage](ck)
    caplog.set_level(logging.WARNING, logger="pipeline")

    assert main(["run", str(shot), "-q", "--checkpoint-every", "4"]) == 0
    assert sha(out) == whole  # the same bytes as an undamaged, uninterrupted run
    assert not ck.exists() and temporaries(out.parent) == []
    report = json.loads(report_path(out).read_text())
    said = [w for w in report["characters"][0]["warnings"] if "checkpoint" in w]
    assert len(said) == 1 and "discarded" in said[0] and str(ck) in said[0]
    assert "simulated from the start" in said[0]
    assert report["checkpoint"]["resumed_at"] is None
    logged = [r.getMessage() for r in caplog.records if "discarded" in r.getMessage()]
    assert logged and str(ck) in logged[0]
    assert "Traceback" not in capsys.readouterr().err


def test_a_good_checkpoint_is_still_resumed(saved):
    shot, out, keep, whole = saved
    ck = checkpoint_path(out)
    shutil.rmtree(ck, ignore_errors=True)
    shutil.copytree(keep, ck)
    assert main(["run", str(shot), "-q", "--checkpoint-every", "4"]) == 0
    report = json.loads(report_path(out).read_text())
    assert report["checkpoint"]["resumed_at"] == 9.0 and sha(out) == whole
    assert not any("checkpoint" in w for w in report["characters"][0]["warnings"])


def test_a_file_where_the_checkpoint_folder_goes_is_refused(saved, capsys, no_simulation):
    shot, out, keep, whole = saved
    ck = checkpoint_path(out)
    shutil.rmtree(ck, ignore_errors=True)
    ck.write_bytes(b"not a folder")
    try:
        assert main(["run", str(shot), "-q", "--checkpoint-every", "4"]) == 2
        err = capsys.readouterr().err
        assert str(ck) in err and "Traceback" not in err
    finally:
        ck.unlink()
