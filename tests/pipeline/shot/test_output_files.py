"""What a run does to the files around its output (issue 16, defects 6, 8 and 14).

- Only a regular file at the output's or the report's path is replaced: a named pipe or
  a device node there is refused by ``run`` and ``check`` (exit code 2, naming the
  path) before anything is simulated, and left as it was.
- A full disk while the report, the cache or a checkpoint is written exits 2 with one
  short line naming the file and the error, the previous cache and report intact and no
  temporary left. The fault is made at the edge of the process: the system calls that
  write and fsync (``os.write``, ``os.fsync``), and the kernel's own file size limit
  (``RLIMIT_FSIZE``) for the USD writer, whose writes Python cannot see.
- ``secondary check`` writes nothing, a shot with a subspace included.
"""

from __future__ import annotations

import errno
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.output.report import report_path

from tests.pipeline.batch.helpers import demo_cache, shot_data, temporaries, write_yaml

REPO = Path(__file__).resolve().parents[3]
#: the longest an error line may be (the cache's used to be ~20 KB of USD's repetitions)
SHORT = 400


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return demo_cache(tmp_path_factory.mktemp("outfiles"))


def _shot(tmp_path, cache, **extra) -> Path:
    return write_yaml(tmp_path / "shot.yaml",
                      shot_data(cache, "out/o.usdc", frames=(1, 3), **extra))


def _tree(folder: Path) -> dict:
    """Every path under ``folder`` with its kind, size and modification time."""
    out = {}
    for p in sorted(folder.rglob("*")):
        st = p.lstat()
        out[str(p.relative_to(folder))] = (stat.S_IFMT(st.st_mode), st.st_size,
                                           st.st_mtime_ns)
    return out


# ------------------------------------------------------------------ special files


@pytest.mark.parametrize("where", ["output", "report"])
@pytest.mark.parametrize("command", ["check", "run"])
def test_a_named_pipe_at_the_output_is_refused_and_kept(tmp_path, cache, capsys, where,
                                                        command, no_simulation):
    shot = _shot(tmp_path, cache)
    out = tmp_path / "out" / "o.usdc"
    out.parent.mkdir()
    fifo = out if where == "output" else report_path(out)
    os.mkfifo(fifo)
    assert main([command, str(shot)] + (["-q"] if command == "run" else [])) == 2
    err = capsys.readouterr().err
    assert str(fifo) in err and "named pipe" in err and "Traceback" not in err
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(p.name for p in out.parent.iterdir()) == [fifo.name]


@pytest.mark.parametrize("kind", ["folder", "named pipe"])
@pytest.mark.parametrize("command", ["check", "run"])
def test_anything_but_a_file_at_the_lock_path_is_refused_by_check_as_by_run(
        tmp_path, cache, capsys, command, kind, no_simulation):
    """Second probe of issue 16: a folder at ``<output>.lock`` stopped ``run`` (exit 2)
    while ``check`` said ok, against "check refuses what run refuses"."""
    shot = _shot(tmp_path, cache)
    out = tmp_path / "out" / "o.usdc"
    out.parent.mkdir()
    lock = out.parent / "o.usdc.lock"
    lock.mkdir() if kind == "folder" else os.mkfifo(lock)
    assert main([command, str(shot)] + (["-q"] if command == "run" else [])) == 2
    err = capsys.readouterr().err
    assert str(lock) in err and "lock" in err and "Traceback" not in err
    assert sorted(p.name for p in out.parent.iterdir()) == [lock.name]


def _device(path: Path) -> None:
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # what /dev/null is
    except (PermissionError, AttributeError):
        pytest.skip("cannot make a device node here (needs CAP_MKNOD)")


def _socket(path: Path):
    import socket

    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))
    return s


@pytest.mark.parametrize("kind", ["character device", "socket"])
@pytest.mark.parametrize("command", ["check", "run"])
def test_a_device_node_or_socket_at_the_output_is_refused(tmp_path, cache, capsys, command,
                                                          kind, no_simulation):
    shot = _shot(tmp_path, cache)
    out = tmp_path / "out" / "o.usdc"
    out.parent.mkdir()
    held = _device(out) if kind == "character device" else _socket(out)
    try:
        assert main([command, str(shot)] + (["-q"] if command == "run" else [])) == 2
        err = capsys.readouterr().err
        assert str(out) in err and kind in err and "Traceback" not in err
        assert not stat.S_ISREG(os.lstat(out).st_mode)
        assert sorted(p.name for p in out.parent.iterdir()) == ["o.usdc"]
    finally:
        if held is not None:
            held.close()


# ------------------------------------------------------------------ a full disk


def _fd_path(fd: int) -> str:
    try:
        return os.readlink(f"/proc/self/fd/{fd}")
    except OSError:
        return ""


def _full_disk(monkeypatch, name_part: str, calls=("write", "fsync")):
    """``os.write`` and ``os.fsync`` of files whose name holds ``name_part`` fail with
    ENOSPC (as a full disk, or an NFS server out of space at fsync, makes them)."""
    for call in calls:
        real = getattr(os, call)

        def failing(fd, *args, _real=real):
            if name_part in _fd_path(fd):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return _real(fd, *args)

        monkeypatch.setattr(os, call, failing)


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd")
@pytest.mark.parametrize("call", ["write", "fsync"])
def test_a_full_disk_while_writing_the_report_exits_2_and_keeps_the_previous_pair(
        tmp_path, cache, capsys, monkeypatch, call):
    shot = _shot(tmp_path, cache)
    out = tmp_path / "out" / "o.usdc"
    assert main(["run", str(shot), "-q"]) == 0
    before = (out.read_bytes(), report_path(out).read_bytes())
    capsys.readouterr()

    _full_disk(monkeypatch, ".o.usdc.report.json.", calls=(call,))
    write_yaml(shot, shot_data(cache, "out/o.usdc", frames=(1, 4)))  # a new result
    assert main(["run", str(shot), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err) < SHORT and "\n" not in err, err
    assert str(report_path(out)) in err and "ENOSPC" in err
    assert (out.read_bytes(), report_path(out).read_bytes()) == before
    assert temporaries(tmp_path) == [] and not (tmp_path / "out" / "o.usdc.lock").exists()


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd")
def test_a_full_disk_while_saving_a_checkpoint_exits_2(tmp_path, cache, capsys,
                                                       monkeypatch):
    shot = _shot(tmp_path, cache)
    _full_disk(monkeypatch, ".checkpoint/")
    assert main(["run", str(shot), "-q", "--checkpoint-every", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err) < SHORT and "\n" not in err, err
    assert "cannot save the checkpoint" in err and "ENOSPC" in err
    assert not (tmp_path / "out" / "o.usdc").exists() and temporaries(tmp_path) == []


#: a run whose files may not grow beyond the limit (bytes): writes past it fail with
#: EFBIG, as USD's writes to a full disk fail with ENOSPC
_LIMITED_RUN = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[2]), int(sys.argv[2])))
from pipeline.cli import main
sys.exit(main(["run", sys.argv[1], "-q"]))
"""


@pytest.mark.skipif(not hasattr(signal, "SIGXFSZ"), reason="needs RLIMIT_FSIZE")
def test_a_cache_that_cannot_be_written_gives_one_short_line(tmp_path, cache):
    # the first output holds every frame of the stage (outside_range: rig): large enough
    # that a third of it leaves room for everything else the run writes (the lock, logs)
    shot = _shot(tmp_path, cache, outside_range="rig")
    out = tmp_path / "out" / "o.usdc"
    assert main(["run", str(shot), "-q"]) == 0
    before = (out.read_bytes(), report_path(out).read_bytes())
    limit = out.stat().st_size // 3
    assert limit > 100_000
    write_yaml(shot, shot_data(cache, "out/o.usdc", frames=(1, 4), outside_range="rig"))
    res = subprocess.run([sys.executable, "-c", _LIMITED_RUN, str(shot), str(limit)],
                         env=os.environ | {"PYTHONPATH": str(REPO)}, capture_output=True,
                         text=True, timeout=600)
    err = res.stderr.strip()
    assert res.returncode == 2, err
    assert len(err) < SHORT and "\n" not in err, err[:2000]
    assert str(out) in err and "EFBIG" in err
    assert (out.read_bytes(), report_path(out).read_bytes()) == before
    assert temporaries(tmp_path) == []


def test_usds_repeated_write_errors_become_the_one_os_error():
    from pipeline.usd.output import usd_error_text

    one = ("Error in 'pxrInternal_v0_26_11__pxrReserved__::ArFilesystemWritableAsset::Write' "
           "at line 78 in file /opt/USD/pxr/usd/ar/filesystemWritableAsset.cpp : 'Error "
           "occurred writing file: No space left on device' Error in "
           "'pxrInternal_v0_26_11__pxrReserved__::WriteToAsset' at line 242 in file "
           "/opt/USD/pxr/usd/sdf/crateFile.cpp : 'Failed writing usdc data: Error occurred "
           "writing file: No space left on device'")
    text = " ".join([one] * 100)
    assert len(text) > 20_000
    assert usd_error_text(text) == "No space left on device (ENOSPC)"
    other = ("Error in 'f' at line 1 in file x.cpp : 'Cannot export layer: unsupported "
             "thing' Error in 'g' at line 2 in file y.cpp : 'more'")
    assert usd_error_text(other) == "Cannot export layer: unsupported thing"


# ------------------------------------------------------------------ check writes nothing


def test_check_writes_nothing_not_even_a_subspace_cache(tmp_path, cache, capsys,
                                                        monkeypatch):
    monkeypatch.delenv("SECONDARY_CACHE", raising=False)
    character = {"prim": "/Demo/blob", "sim_mesh": {"type": "voxel", "resolution": 4},
                 "subspace": {"modes": 6, "clusters": 8}}
    shot = write_yaml(tmp_path / "shot.yaml", shot_data(cache, "out/sub/o.usdc",
                                                        frames=(1, 3)) | {
        "characters": [character]})
    before = _tree(tmp_path)
    assert main(["check", str(shot)]) == 0
    assert _tree(tmp_path) == before
    assert "built; not cached" in capsys.readouterr().out

    assert main(["run", str(shot), "-q"]) == 0  # the run caches it beside the output ...
    cached = list((tmp_path / "out" / "sub" / ".secondary_cache").glob("*.npz"))
    assert len(cached) == 1
    before = _tree(tmp_path)
    capsys.readouterr()
    assert main(["check", str(shot)]) == 0      # ... and a check reads it, writing nothing
    assert "(loaded," in capsys.readouterr().out
    assert _tree(tmp_path) == before
