"""The one atomic writer (pipeline.files.atomic): whole files or none, the previous file
kept on failure, the usual permissions, and stale temporaries told from live ones."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pipeline.files import atomic


def test_a_finished_write_replaces_the_target_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "sub" / "out.json"
    atomic.write_json_atomic(target, {"a": 1})
    atomic.write_json_atomic(target, {"a": 2})
    assert target.read_text() == '{\n "a": 2\n}\n'
    assert sorted(p.name for p in target.parent.iterdir()) == ["out.json"]


def test_a_failed_write_keeps_the_previous_file(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic.atomic_file(target) as f:
            f.write(b"half a ")
            raise RuntimeError("disk on fire")
    with pytest.raises(KeyboardInterrupt):
        with atomic.atomic_path(target) as tmp:
            tmp.write_bytes(b"new")
            raise KeyboardInterrupt
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_written_files_get_the_umask_permissions_not_mkstemps(tmp_path):
    old = os.umask(0o022)
    try:
        atomic.write_text_atomic(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644


def test_temporaries_keep_the_target_suffix_and_name_their_writer(tmp_path):
    tmp = atomic.temporary_name(tmp_path / "shot.usdc")
    assert tmp.parent == tmp_path and tmp.name.startswith(".shot.usdc.")
    assert tmp.suffix == ".usdc" and f".{os.getpid()}." in tmp.name
    assert atomic.temporary_name(tmp_path / "shot.usdc") != tmp


def test_stale_temporaries_are_only_those_of_gone_writers_on_this_host(tmp_path):
    target = tmp_path / "o.usdc"
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    gone = tmp_path / f".o.usdc.{atomic._HOST}.{proc.pid}.00000000.tmp.usdc"
    live = atomic.temporary_name(target)                        # this process: alive
    remote = tmp_path / f".o.usdc.elsewhere.{proc.pid}.00000001.tmp.usdc"
    other_target = tmp_path / f".o.usdc.report.json.{atomic._HOST}.{proc.pid}.00000002.tmp.json"
    for p in (gone, live, remote, other_target):
        p.write_bytes(b"")
    assert atomic.stale_temporaries(target) == [gone]


@pytest.mark.parametrize("kind", ["named pipe", "folder"])
def test_only_a_regular_file_is_replaced(tmp_path, kind):
    """Second probe of issue 16: ``compare --json``/``--plot`` and ``batch --summary``
    put a regular file in place of a named pipe (exit 0); every atomic write refuses
    what is not a regular file, before writing, and leaves it as it was."""
    from pipeline.errors import InputError

    target = tmp_path / "t.json"
    os.mkfifo(target) if kind == "named pipe" else target.mkdir()
    for write in (lambda: atomic.write_json_atomic(target, {"a": 1}),
                  lambda: atomic.write_text_atomic(target, "x")):
        with pytest.raises(InputError, match=kind):
            write()
    assert (target.is_fifo() if kind == "named pipe" else target.is_dir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.json"]
