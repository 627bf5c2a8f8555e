"""The output's lock (issue 16, defect 3): two runs of one output at the same time, on
real processes: the second is refused at once (exit code 2, naming the holder and how to
clear the lock) and the first finishes untouched; a lock whose holder is gone is taken
over; a live run's temporaries are never removed by another run's cleanup."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pipeline.errors import InputError
from pipeline.files.atomic import stale_temporaries
from pipeline.output import lock as lock_module
from pipeline.output.lock import OutputLock, OutputLocked, lock_path
from pipeline.output.pair import OutputPair
from pipeline.output.report import report_path

from tests.pipeline.batch.helpers import demo_cache, sha, shot_data, temporaries, write_yaml

REPO = Path(__file__).resolve().parents[3]
#: seconds a helper process may take to reach the point the test waits for
WAIT_S = 120.0


def _env() -> dict:
    return os.environ | {"PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"}


def _wait_for(path: Path, proc: subprocess.Popen) -> None:
    t0 = time.monotonic()
    while not path.exists():
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"the helper ended (exit {proc.returncode}) early: {err}")
        assert time.monotonic() - t0 < WAIT_S, f"{path} never appeared"
        time.sleep(0.01)


def _write_lock(output, **record) -> Path:
    path = lock_path(output)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                                "started": "2026-12-23T21:00:00+00:00",
                                "command": "secondary run other.yaml", "token": "0" * 16}
                               | record))
    return path


@pytest.fixture
def dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.fixture
def live_pid():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    yield proc.pid
    proc.kill()
    proc.wait()


# ------------------------------------------------------------------ the lock itself


def test_a_held_lock_refuses_a_second_taker_and_is_gone_once_given_back(tmp_path):
    out = tmp_path / "out" / "o.usdc"
    with OutputLock(out) as held:
        record = json.loads(held.path.read_text())
        assert record["host"] == socket.gethostname() and record["pid"] == os.getpid()
        assert held.path == tmp_path / "out" / "o.usdc.lock"
        with pytest.raises(OutputLocked) as err:
            OutputLock(out).acquire()
        text = str(err.value)
        assert isinstance(err.value, InputError) and err.value.exit_code == 2
        assert f"process {os.getpid()} on this host" in text
        assert str(held.path) in text and "delete" in text
    assert not held.path.exists()


def test_a_lock_of_a_dead_process_on_this_host_is_taken_over(tmp_path, dead_pid):
    out = tmp_path / "o.usdc"
    _write_lock(out, pid=dead_pid)
    with OutputLock(out) as held:
        assert json.loads(held.path.read_text())["pid"] == os.getpid()
    assert not held.path.exists() and list(tmp_path.iterdir()) == []


def test_a_lock_of_a_live_process_on_this_host_is_kept(tmp_path, live_pid):
    out = tmp_path / "o.usdc"
    path = _write_lock(out, pid=live_pid)
    with pytest.raises(OutputLocked, match=f"process {live_pid} on this host"):
        OutputLock(out).acquire()
    assert json.loads(path.read_text())["pid"] == live_pid


def test_a_reused_pid_is_not_taken_for_the_holder(tmp_path, live_pid):
    out = tmp_path / "o.usdc"
    start = lock_module._process_start(live_pid)
    if start is None:
        pytest.skip("process start times cannot be read here (no /proc)")
    _write_lock(out, pid=live_pid, process_start=start + 1)
    with OutputLock(out):
        pass


def test_another_hosts_lock_is_stale_only_after_its_documented_age(tmp_path):
    out = tmp_path / "o.usdc"
    path = _write_lock(out, host="farm-node-7", pid=1234)
    with pytest.raises(OutputLocked) as err:
        OutputLock(out).acquire()
    assert "host farm-node-7" in str(err.value) and "600 s" in str(err.value)
    old = time.time() - lock_module.STALE_AFTER_S - 60
    os.utime(path, (old, old))
    with OutputLock(out) as held:
        assert json.loads(held.path.read_text())["host"] == socket.gethostname()


def test_a_lock_file_without_a_record_is_left_alone_while_it_may_be_being_written(tmp_path):
    out = tmp_path / "o.usdc"
    path = lock_path(out)
    path.write_bytes(b"")
    with pytest.raises(OutputLocked, match="creating the lock"):
        OutputLock(out).acquire()
    old = time.time() - 3600
    os.utime(path, (old, old))
    with OutputLock(out):
        pass


def test_giving_back_leaves_a_lock_that_is_no_longer_ours(tmp_path, live_pid):
    out = tmp_path / "o.usdc"
    held = OutputLock(out).acquire()
    other = _write_lock(out, pid=live_pid)       # someone cleared ours and took it
    held.release()
    assert json.loads(other.read_text())["pid"] == live_pid


def test_something_else_at_the_lock_path_is_refused(tmp_path):
    out = tmp_path / "o.usdc"
    (tmp_path / "o.usdc.lock").mkdir()
    with pytest.raises(InputError, match="not a regular file"):
        OutputLock(out).acquire()


def test_the_heartbeat_touches_a_held_lock(tmp_path, monkeypatch):
    monkeypatch.setattr(lock_module, "HEARTBEAT_S", 0.02)
    out = tmp_path / "o.usdc"
    with OutputLock(out) as held:
        old = time.time() - 3600
        os.utime(held.path, (old, old))
        t0 = time.monotonic()
        while held.path.stat().st_mtime < old + 1:
            assert time.monotonic() - t0 < 30, "the lock was never touched"
            time.sleep(0.01)


# ------------------------------------------------------------------ real processes

#: a run of the shot whose second frame waits for the file GO (after creating STARTED)
_PAUSED_RUN = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from secondary.solver import Solver
    from pipeline.cli import main

    started, go = Path(sys.argv[2]), Path(sys.argv[3])
    real, calls = Solver.step, [0]

    def step(self, u_r):
        calls[0] += 1
        if calls[0] == 2:
            started.touch()
            while not go.exists():
                time.sleep(0.01)
        return real(self, u_r)

    Solver.step = step
    sys.exit(main(["run", sys.argv[1], "-q"]))
""")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return demo_cache(tmp_path_factory.mktemp("lock"))


def test_a_second_run_of_the_same_output_is_refused_and_the_first_finishes(tmp_path, cache):
    shot = write_yaml(tmp_path / "shot.yaml", shot_data(cache, "out/o.usdc", frames=(1, 4)))
    out = tmp_path / "out" / "o.usdc"
    started, go = tmp_path / "started", tmp_path / "go"
    first = subprocess.Popen([sys.executable, "-c", _PAUSED_RUN, str(shot), str(started),
                              str(go)], env=_env(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(started, first)                 # the first run is simulating
        second = subprocess.run([sys.executable, "-m", "pipeline.cli", "run", str(shot), "-q"],
                                env=_env(), capture_output=True, text=True, timeout=WAIT_S)
        assert second.returncode == 2, second.stderr
        assert "another run is writing this output" in second.stderr
        assert f"process {first.pid} on this host" in second.stderr
        assert str(lock_path(out)) in second.stderr and "Traceback" not in second.stderr
        assert not out.exists()
        go.touch()
        stdout, stderr = first.communicate(timeout=WAIT_S)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == 0, stderr
    report = json.loads(report_path(out).read_text())
    assert report["cache_sha256"] == sha(out)
    assert not lock_path(out).exists() and temporaries(tmp_path) == []


#: a writer that stages a temporary of the output, says so, and waits to be killed
_WRITER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from pipeline.files.atomic import staged_path

    tmp = staged_path(Path(sys.argv[1]))
    tmp.write_bytes(b"half a cache")
    Path(sys.argv[2]).write_text(str(tmp))
    time.sleep(600)
""")


def test_another_runs_cleanup_removes_only_the_temporaries_of_dead_writers(tmp_path):
    out = tmp_path / "out" / "o.usdc"
    said = tmp_path / "tmp_name"
    writer = subprocess.Popen([sys.executable, "-c", _WRITER, str(out), str(said)],
                              env=_env(), stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(said, writer)
        live = Path(said.read_text())
        assert OutputPair(out).clean_stale() == [] and live.exists()   # a live writer's
        writer.send_signal(signal.SIGKILL)
        writer.wait()
        assert stale_temporaries(out) == [live]
        assert OutputPair(out).clean_stale() == [live] and not live.exists()
    finally:
        if writer.poll() is None:
            writer.kill()
            writer.wait()


def test_a_lock_given_back_leaves_no_folder_it_made_for_nothing(tmp_path):
    out = tmp_path / "a" / "b" / "o.usdc"
    with OutputLock(out):
        pass
    assert list(tmp_path.iterdir()) == []
    with OutputLock(out):
        out.write_bytes(b"a cache")             # the run wrote: its folder stays
    assert out.read_bytes() == b"a cache"


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs /proc")
def test_a_lock_of_an_ended_process_not_yet_reaped_is_taken_over(tmp_path):
    out = tmp_path / "o.usdc"
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    try:
        t0 = time.monotonic()
        while Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
            assert time.monotonic() - t0 < WAIT_S
            time.sleep(0.01)
        _write_lock(out, pid=proc.pid)              # ended, its parent (us) not waited yet
        with OutputLock(out) as held:
            assert json.loads(held.path.read_text())["pid"] == os.getpid()
    finally:
        proc.wait()


def test_a_lock_of_another_container_with_this_host_name_is_not_asked_by_pid(tmp_path,
                                                                              dead_pid):
    """Containers with host networking share the host name, not their pids."""
    out = tmp_path / "o.usdc"
    _write_lock(out, pid=dead_pid, pid_namespace="pid:[1]")
    if lock_module._pid_namespace() in (None, "pid:[1]"):
        pytest.skip("no pid namespaces here")
    with pytest.raises(OutputLocked, match="600 s"):
        OutputLock(out).acquire()
