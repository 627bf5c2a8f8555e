"""The local backend: a supervisor over worker processes on this machine.

Each job runs in a fresh process (``python -m pipeline.batch.worker``, see
:mod:`pipeline.batch.worker`), at most ``workers`` at a time, each with
:func:`~pipeline.batch.backend.blas_environment` threads so that together they never
oversubscribe the cores. The supervisor is a plain loop over :class:`subprocess.Popen`
objects, not a multiprocessing pool (which hangs or breaks when a worker is killed): it
reads each worker's events, notices a worker that ended without a result (SIGKILL, the
out-of-memory killer, SIGTERM from outside) and starts its job again, up to ``retries``
times; the shot then resumes from its checkpoint. When the supervisor itself is stopped
(SIGTERM, Ctrl-C) it passes SIGTERM on to its workers, waits for them to save and clean
up, and re-raises.
"""

from __future__ import annotations

import json
import logging
import os
import selectors
import signal
import subprocess
import sys
import time
from collections import deque
from pathlib import Path

from .backend import DEFAULT_RETRIES, Events, blas_environment
from .plan import entry

__all__ = ["LocalBackend", "GRACE_S"]

log = logging.getLogger(__name__)

#: seconds stopped workers get to finish cleanly before they are killed
GRACE_S = 30.0
#: seconds between checks of the workers
POLL_S = 0.1


class _Task:
    """A job in a worker process."""

    def __init__(self, job: dict, attempt: int, proc: subprocess.Popen, log_file):
        self.job, self.attempt, self.proc, self.log_file = job, attempt, proc, log_file
        self.buffer = b""
        self.result = None
        self.spawned = time.perf_counter()
        self.startup_s = None


def _describe_exit(rc: int) -> str:
    if rc < 0:
        try:
            return f"was killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"was killed by signal {-rc}"
    if rc == 128 + signal.SIGTERM:
        return "was stopped by SIGTERM"
    return f"exited with code {rc} and no result"


class LocalBackend:
    """Jobs in worker processes on this machine (see the module docstring).

    Parameters
    ----------
    workers : int
        Processes at a time.
    retries : int
        Times a job whose worker died is run again.
    """

    name = "local"
    #: the worker process's command line
    command = (sys.executable, "-m", "pipeline.batch.worker")

    def __init__(self, workers: int, retries: int = DEFAULT_RETRIES):
        self.workers = int(workers)
        self.retries = int(retries)
        self.env = os.environ | blas_environment(self.workers)

    # -- one worker ------------------------------------------------------------------

    def _start(self, job: dict, attempt: int, sel) -> _Task:
        Path(job["log"]).parent.mkdir(parents=True, exist_ok=True)
        log_file = open(job["log"], "ab")
        proc = subprocess.Popen(list(self.command),
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=log_file, env=self.env)
        task = _Task(job, attempt, proc, log_file)
        try:
            proc.stdin.write(json.dumps(job | {"attempt": attempt}, default=str).encode())
            proc.stdin.close()
        except BrokenPipeError:  # it died at once: noticed like any other death
            pass
        os.set_blocking(proc.stdout.fileno(), False)
        sel.register(proc.stdout, selectors.EVENT_READ, task)
        return task

    def _read(self, task: _Task, events: Events) -> None:
        while True:
            try:
                chunk = os.read(task.proc.stdout.fileno(), 1 << 16)
            except BlockingIOError:
                break
            if not chunk:
                break
            task.buffer += chunk
        *lines, task.buffer = task.buffer.split(b"\n")
        for line in lines:
            try:
                ev = json.loads(line)
            except ValueError:
                log.warning("worker %d wrote a line that is not an event: %r",
                            task.proc.pid, line[:200])
                continue
            kind = ev.get("event")
            if kind == "ready":
                task.startup_s = round(time.perf_counter() - task.spawned, 3)
            elif kind == "frames":
                events.frames(task.job, ev["prim"], ev["done"], ev["total"])
            elif kind == "result":
                task.result = ev["result"]

    def _close(self, task: _Task, sel) -> None:
        sel.unregister(task.proc.stdout)
        task.proc.stdout.close()
        task.log_file.close()

    def _finish(self, task: _Task, queue: deque, events: Events) -> None:
        job = task.job
        if task.result is not None:
            result = dict(task.result)
            if job["kind"] == "shot":
                result["startup_s"] = task.startup_s
            events.finished(job, result)
            if job["kind"] == "shot" and result.get("status") == "ok" and job.get("preview"):
                queue.appendleft((job["preview"], 1))
            return
        reason = f"the worker (pid {task.proc.pid}) {_describe_exit(task.proc.returncode)}"
        if task.attempt <= self.retries:
            events.retrying(job, f"{reason}: running it again (attempt {task.attempt + 1} of "
                                 f"{self.retries + 1}), from its checkpoint if it has one")
            queue.appendleft((job, task.attempt + 1))
            return
        message = f"{reason}, {task.attempt} time(s); see {job['log']}"
        if job["kind"] == "preview":
            events.finished(job, {"preview": None, "preview_status": "failed",
                                  "preview_message": message})
        else:
            events.finished(job, entry(job["shot"], "failed", job.get("output"),
                                       message=message, log=job["log"],
                                       attempts=task.attempt))

    # -- the supervisor --------------------------------------------------------------

    def run(self, jobs: list, events: Events) -> None:
        """Run ``jobs`` (see :mod:`pipeline.batch.backend`)."""
        queue = deque((job, 1) for job in jobs)
        running: list[_Task] = []
        sel = selectors.DefaultSelector()
        try:
            while queue or running:
                while queue and len(running) < self.workers:
                    job, attempt = queue.popleft()
                    running.append(self._start(job, attempt, sel))
                    events.started(job, attempt)
                for key, _ in sel.select(timeout=POLL_S):
                    self._read(key.data, events)
                for task in [t for t in running if t.proc.poll() is not None]:
                    self._read(task, events)
                    self._close(task, sel)
                    running.remove(task)
                    self._finish(task, queue, events)
        except BaseException:
            self._stop(running, sel, events)
            raise
        finally:
            sel.close()

    def _stop(self, running: list, sel, events: Events) -> None:
        """SIGTERM to every worker, a grace period, then SIGKILL for those still there."""
        for t in running:
            if t.proc.poll() is None:
                t.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + GRACE_S
        for t in running:
            try:
                t.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                t.proc.kill()
                t.proc.wait()
            self._read(t, events)
            if t.result is not None:
                events.finished(t.job, t.result)
            self._close(t, sel)
