"""The lock of an output: one run at a time writes a cache, its report and its checkpoint.

:func:`pipeline.shot.run.run_shot` takes the lock before it opens the checkpoint or
removes stale temporaries, and gives it back once the pair is published or the run has
failed or been stopped. The lock is the file ``<output>.lock`` beside the output,
created exclusively (``O_CREAT | O_EXCL``: atomic on local file systems and on NFS
version 3 and later, which farms share outputs on), holding JSON: the ``host``, the
``pid`` and its ``pid_namespace`` (containers that share a host name have their own),
the process's start on that host (``process_start``, so that a reused pid is not taken
for the holder), when the run started (``started``, UTC) and its ``command``. While a run holds the lock it touches the file every :data:`HEARTBEAT_S`
seconds.

A second run of the same output finds the lock and

* takes it over when its holder is gone: a run of this host whose process no longer
  runs (killed, out of memory, the machine rebooted);
* takes it over when its holder is on another host (or in another container of this
  one) and the file has not been touched
  for :data:`STALE_AFTER_S` seconds (that machine crashed or lost the file system: its
  processes cannot be asked from here; the hosts' clocks are taken to agree within a
  few minutes, as NTP keeps them);
* otherwise refuses at once, before simulating anything: :class:`OutputLocked` (exit
  code 2) names the holder, the lock file and how to clear it. It does not wait: two
  runs of one output at the same time are two tasks writing one file, a mistake to fix
  rather than a queue.

A stale lock is taken over by renaming it aside, checking that the file moved is the
one found stale (else it is put back), and creating a fresh one; two runs that find
the same stale lock cannot both take it.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import secrets
import socket
import stat
import sys
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

from ..errors import InputError
from ..files.atomic import os_error_text, process_alive

__all__ = ["OutputLock", "OutputLocked", "lock_path", "HEARTBEAT_S", "STALE_AFTER_S"]

log = logging.getLogger(__name__)

#: seconds between touches of a held lock
HEARTBEAT_S = 30.0
#: seconds without a touch after which another host's lock is stale
STALE_AFTER_S = 600.0
#: seconds a lock file without its record yet (being written) is left alone
_EMPTY_GRACE_S = 30.0
#: attempts at creating the lock when stale locks keep being found
_ATTEMPTS = 5


def lock_path(output) -> Path:
    """``out/sh020.usdc`` -> ``out/sh020.usdc.lock``."""
    output = Path(output)
    return output.with_name(output.name + ".lock")


def _make_folders(folder: Path) -> list:
    """Make ``folder`` and its missing parents; returns those made, innermost first."""
    missing = []
    while not folder.exists():
        missing.append(folder)
        if folder.parent == folder:
            break
        folder = folder.parent
    for f in reversed(missing):
        f.mkdir(exist_ok=True)
    return missing


class OutputLocked(InputError):
    """Another run holds the output's lock (exit code 2)."""


def _process_start(pid: int):
    """When process ``pid`` started on this host (clock ticks since boot; Linux), or
    None where that cannot be read."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
        return int(text.rsplit(")", 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def _pid_namespace():
    """This process's pid namespace (Linux: ``"pid:[4026531836]"``), or None. Containers
    that share a host name (host networking) have their own: a pid of another
    namespace cannot be asked about from here."""
    try:
        return os.readlink("/proc/self/ns/pid")
    except OSError:
        return None


def _record() -> dict:
    now = time.time()
    return {"host": socket.gethostname(), "pid": os.getpid(),
            "pid_namespace": _pid_namespace(),
            "process_start": _process_start(os.getpid()),
            "started": datetime.fromtimestamp(now, timezone.utc).isoformat(timespec="seconds"),
            "command": " ".join(sys.argv)[:500], "token": secrets.token_hex(8)}


class OutputLock:
    """The lock of ``output`` (see the module docstring); a context manager.

    Parameters
    ----------
    output : path
        The cache the lock guards (with its report and checkpoint).
    """

    def __init__(self, output):
        self.output = Path(output)
        self.path = lock_path(self.output)
        self._record = None
        self._stop = threading.Event()
        self._beat = None
        self._made = []   # the folders this lock made, innermost first

    @property
    def held(self) -> bool:
        return self._record is not None

    # -- taking it -------------------------------------------------------------------

    def acquire(self) -> "OutputLock":
        """Take the lock (a stale one is taken over); raises :class:`OutputLocked` when a
        live run holds it, :class:`InputError` when the lock file cannot be written."""
        if self.held:
            return self
        try:
            self._made = _make_folders(self.path.parent)
        except OSError as exc:
            raise InputError(f"cannot make the output's folder ({os_error_text(exc)})",
                             path=self.output) from None
        try:
            for _ in range(_ATTEMPTS):
                if self._create():
                    self._start_heartbeat()
                    return self
                found = self._read(self.path)
                if found is None:       # removed in the meantime: try again
                    continue
                why = self._stale(found)
                if why is None:
                    raise OutputLocked(self._held_message(found), path=self.output)
                log.warning("%s: taking over the lock of a run that is gone (%s)", self.path,
                            why)
                self._take_over(found)
            raise OutputLocked(f"could not take the lock {self.path}: other runs keep "
                               "taking it; try again", path=self.output)
        except InputError:
            self._remove_folders()
            raise

    def _create(self) -> bool:
        record = _record()
        data = (json.dumps(record, indent=1) + "\n").encode()
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            return False
        except OSError as exc:
            raise InputError(f"cannot write the lock file {self.path} "
                             f"({os_error_text(exc)})", path=self.output) from None
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        except OSError as exc:
            os.close(fd)
            self.path.unlink(missing_ok=True)
            raise InputError(f"cannot write the lock file {self.path} "
                             f"({os_error_text(exc)})", path=self.output) from None
        os.close(fd)
        self._record = record
        return True

    def _read(self, path: Path):
        """The record of the lock file at ``path`` plus its age (s), {} when it holds none
        yet, or None when it is gone."""
        try:
            st = os.stat(path)
        except FileNotFoundError:
            return None
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{path} is in the way of the output's lock file (it is not a "
                             "regular file): remove it", path=self.output)
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            data = {}
        if not isinstance(data, dict):
            data = {}
        return data | {"_age": time.time() - st.st_mtime}

    def _stale(self, found: dict) -> str | None:
        """Why the lock ``found`` is stale, or None while its holder may be running."""
        age = found["_age"]
        host, pid = found.get("host"), found.get("pid")
        if not isinstance(pid, int) or not isinstance(host, str):
            if age > _EMPTY_GRACE_S:
                return f"a lock file without a record, untouched for {age:.0f} s"
            return None
        ours = _pid_namespace()
        theirs = found.get("pid_namespace")
        if host == socket.gethostname() and (ours is None or theirs is None or ours == theirs):
            if not process_alive(pid):
                return f"process {pid} of this host no longer runs"
            start = found.get("process_start")
            now = _process_start(pid)
            if start is not None and now is not None and start != now:
                return f"process {pid} of this host is another process now"
            return None
        if age > STALE_AFTER_S:
            return (f"host {host} has not touched it for {age:.0f} s (more than "
                    f"{STALE_AFTER_S:.0f})")
        return None  # another host (or another container of this one): it may be running

    def _take_over(self, found: dict) -> None:
        aside = self.path.with_name(f".{self.path.name}.{os.getpid()}."
                                    f"{secrets.token_hex(4)}.stale")
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return
        moved = self._read(aside) or {}
        if moved.get("token") == found.get("token") and \
                moved.get("pid") == found.get("pid"):
            aside.unlink(missing_ok=True)
            return
        # a run made a fresh lock between our look and the rename: give it back
        try:
            os.link(aside, self.path)
        except OSError:
            pass
        aside.unlink(missing_ok=True)

    def _held_message(self, found: dict) -> str:
        if "host" not in found:
            return (f"another run is creating the lock {self.path} right now: wait for it, "
                    "or, if no run of this output is going, delete that file")
        here = found["host"] == socket.gethostname() and \
            found.get("pid_namespace") in (None, _pid_namespace())
        where = "this host" if here else f"host {found['host']}"
        since = found.get("started", "an unknown time")
        cmd = f" ({found['command']})" if found.get("command") else ""
        clear = (f"if that process is gone, delete {self.path}" if where == "this host" else
                 f"it is taken for stale once untouched for {STALE_AFTER_S:.0f} s; if that "
                 f"run is gone for sure, delete {self.path}")
        return (f"another run is writing this output: process {found['pid']} on {where}, "
                f"started {since}{cmd}, holds the lock {self.path}. Wait for it to finish; "
                f"{clear}")

    # -- keeping and giving it back ---------------------------------------------------

    def _start_heartbeat(self) -> None:
        self._stop.clear()
        self._beat = threading.Thread(target=self._heartbeat, name="secondary-lock",
                                      daemon=True)
        self._beat.start()

    def _heartbeat(self) -> None:
        while not self._stop.wait(HEARTBEAT_S):
            try:
                os.utime(self.path)
            except FileNotFoundError:
                log.warning("%s: the lock file was removed while this run held it", self.path)
                return
            except OSError as exc:
                log.warning("%s: could not touch the lock file (%s)", self.path,
                            os_error_text(exc))

    def release(self) -> None:
        """Give the lock back (only if the file is still this run's)."""
        if not self.held:
            return
        self._stop.set()
        if self._beat is not None:
            self._beat.join(timeout=5.0)
            self._beat = None
        token, self._record = self._record["token"], None
        try:
            found = self._read(self.path)
        except InputError:
            return
        if found is not None and found.get("token") == token:
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass
            except OSError as exc:
                if exc.errno != errno.ENOENT:
                    log.warning("%s: could not remove the lock file (%s)", self.path,
                                os_error_text(exc))
        self._remove_folders()

    def _remove_folders(self) -> None:
        """Remove the folders the lock made that are still empty (a run refused before
        writing anything leaves no output folder behind)."""
        for folder in self._made:
            try:
                folder.rmdir()
            except OSError:
                break  # not empty: the run wrote there (or another run is writing)
        self._made = []

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False
