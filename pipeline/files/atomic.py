"""The one atomic writer: every file this tool writes appears whole or not at all.

A file is written to a temporary name in its target's folder (same file system, so the
rename is atomic), flushed and fsynced, given the usual permissions (``0666`` less the
umask: ``mkstemp`` would leave it readable by its owner only, and outputs go to farm
and pipeline users), renamed onto the target, and the folder is fsynced so the rename
itself survives a crash. An error or interruption before the rename removes the
temporary and leaves whatever was at the target as it was.

Temporary names say who is writing them::

    .<target name>.<host>.<pid>.<random>.tmp<target suffix>

(hidden, the target's suffix last because some writers choose the format by it: USD,
matplotlib, imageio). :func:`stale_temporaries` finds those whose writer is gone (same
host, process no longer running) so that a later run can remove them without touching
the live temporary of a run still writing the same target.

Three forms, for three kinds of writer:

* :func:`atomic_file`: a writer that takes an open file (JSON, ``np.savez``);
* :func:`atomic_path`: a writer that takes a path (USD's ``Export``, ``savefig``);
* :func:`staged_path` (written with :func:`write_staged` or by name) and :func:`publish`:
  a file written now and put in place later, together with another
  (:class:`pipeline.output.pair.OutputPair`).

Errors of the file system (a full disk) propagate as ``OSError``; the callers that face
users turn them into one-line messages with :func:`os_error_text`.
"""

from __future__ import annotations

import errno
import json
import os
import re
import secrets
import socket
import stat
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_file", "atomic_path", "staged_path", "publish", "write_json_atomic",
           "write_text_atomic", "write_staged", "sync", "temporary_name", "stale_temporaries",
           "process_alive", "os_error_text", "TEMP_MARK"]

#: what marks a temporary name (before the target's suffix)
TEMP_MARK = ".tmp"

_HOST = re.sub(r"[^A-Za-z0-9-]+", "-", socket.gethostname()) or "host"


def temporary_name(target) -> Path:
    """A fresh temporary path for ``target``, in its folder, naming this host and process."""
    target = Path(target)
    return target.with_name(f".{target.name}.{_HOST}.{os.getpid()}.{secrets.token_hex(4)}"
                            f"{TEMP_MARK}{target.suffix}")


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return  # a platform or file system that cannot open folders
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


def publish(tmp, target) -> None:
    """Put a finished, fsynced temporary ``tmp`` in place as ``target``: the usual
    permissions, an atomic rename, and the folder fsynced."""
    tmp, target = Path(tmp), Path(target)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, target)
    _fsync_dir(target.parent)


def sync(path) -> None:
    """fsync a file written by name (before :func:`publish`)."""
    _fsync_file(Path(path))


def os_error_text(exc: OSError) -> str:
    """A short account of an OS error for a message: ``"No space left on device
    (ENOSPC)"`` (the file is named by the message around it)."""
    name = errno.errorcode.get(exc.errno or 0)
    text = exc.strerror or str(exc)
    return f"{text} ({name})" if name else text


def write_staged(tmp, data: bytes) -> None:
    """Write ``data`` to the new file ``tmp`` (from :func:`staged_path`) and fsync it; on
    an error (a full disk) the partial file is removed and the OSError raised."""
    tmp = Path(tmp)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        tmp.unlink(missing_ok=True)
        raise
    os.close(fd)


def not_a_regular_file(path) -> str | None:
    """What ``path`` is when it exists and is not a regular file (after symbolic links):
    ``"a folder"``, ``"a named pipe (FIFO)"``, a device or a socket; else None."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None  # absent (or a dangling link): nothing to replace
    if stat.S_ISREG(mode):
        return None
    for test, kind in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
                       (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return "not a regular file"


def staged_path(target) -> Path:
    """A temporary path for ``target`` (its folder made): the caller writes it,
    :func:`sync` s it and later :func:`publish` es it, or removes it.

    Only a regular file is ever replaced: a folder, named pipe, device or socket at
    ``target`` is a :class:`pipeline.errors.NotAFile` (an InputError) naming it, before
    anything is written (a rename would put a regular file in its place)."""
    target = Path(target)
    kind = not_a_regular_file(target)
    if kind is not None:
        from ..errors import NotAFile

        raise NotAFile(f"{kind} is in its place, not a regular file: only a regular file "
                         "is replaced; choose another path (or remove it)", path=target)
    target.parent.mkdir(parents=True, exist_ok=True)
    return temporary_name(target)


@contextmanager
def atomic_path(target):
    """Yield a temporary path to write ``target`` by name; on success it is fsynced and
    renamed into place, on any error (or interruption) removed."""
    target = Path(target)
    tmp = staged_path(target)
    try:
        yield tmp
        sync(tmp)
        publish(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_file(target, mode: str = "wb", encoding: str | None = None):
    """Yield an open file to write ``target``; on success it is flushed, fsynced and
    renamed into place, on any error (or interruption) removed."""
    target = Path(target)
    tmp = staged_path(target)
    if "b" not in mode and encoding is None:
        encoding = "utf-8"
    try:
        with open(tmp, mode, encoding=encoding) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        publish(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json_atomic(target, data) -> None:
    """Write ``data`` as JSON (indented, no NaN) to ``target`` atomically."""
    with atomic_file(target, "w") as f:
        json.dump(data, f, indent=1, allow_nan=False)
        f.write("\n")


def write_text_atomic(target, text: str) -> None:
    """Write ``text`` (UTF-8) to ``target`` atomically."""
    with atomic_file(target, "w") as f:
        f.write(text)


_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<host>[A-Za-z0-9-]+)\.(?P<pid>\d+)\.[0-9a-f]{8}"
                      + re.escape(TEMP_MARK))


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host (a zombie, ended but not yet reaped by
    its parent, does not)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # someone else's process
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True  # no /proc (macOS): os.kill said it exists
    return state not in ("Z", "X")


def stale_temporaries(target) -> list:
    """Temporaries of ``target`` whose writer is gone: this host's, from a process that
    no longer runs. A temporary of another host (a shared file system) is never taken
    for stale: its writer may be alive there."""
    target = Path(target)
    folder = target.parent
    if not folder.is_dir():
        return []
    out = []
    for p in folder.glob(f".{target.name}.*{TEMP_MARK}*"):
        m = _TEMP_RE.match(p.name)
        if m is None or m["name"] != target.name:
            continue
        if m["host"] == _HOST and not process_alive(int(m["pid"])):
            out.append(p)
    return sorted(out)
