"""One job of a batch, as a worker runs it: a shot (or its contact sheet), its log file,
its progress events and its summary entry.

Both backends call these (a local worker process, a Dask task), so a shot runs the same
way everywhere: :func:`pipeline.shot.run.run_shot` with the batch's checkpoints, its log lines
appended to the shot's log file, a bad shot turned into a ``failed`` entry with the
message, and SIGTERM passed on (the run keeps its checkpoint and leaves no temporary).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import time
from pathlib import Path
from typing import Callable

from pipeline.errors import SecondaryError
from pipeline.output.provenance import up_to_date
from pipeline.output.report import report_path
from pipeline.output.signals import Terminated, signals_unwrapped

from .plan import entry, ms_per_frame, shot_from_job

__all__ = ["run_shot_job", "run_preview_job", "shot_log", "append_log_line", "LOG_FORMAT"]

log = logging.getLogger(__name__)

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
#: the loggers a shot's log file gets
_LOGGERS = ("pipeline", "secondary", "rigs", "py.warnings")
#: at most this many progress events a second per job
EVENT_RATE = 4.0


@contextlib.contextmanager
def shot_log(path):
    """Append this process's pipeline logging (INFO and up) to ``path`` for the block."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(path, mode="a", encoding="utf-8")
    handler.setFormatter(logging.Formatter(LOG_FORMAT))
    handler.setLevel(logging.INFO)
    loggers = [logging.getLogger(n) for n in _LOGGERS]
    levels = [lg.level for lg in loggers]
    logging.captureWarnings(True)
    for lg in loggers:
        lg.addHandler(handler)
        if lg.getEffectiveLevel() > logging.INFO:
            lg.setLevel(logging.INFO)
    try:
        yield
    finally:
        for lg, lvl in zip(loggers, levels):
            lg.removeHandler(handler)
            lg.setLevel(lvl)
        handler.close()


def append_log_line(path, level: int, message: str, name: str = __name__) -> None:
    """Append one line to a shot's log, formatted as `shot_log` formats its lines (for
    the batch's own notes about a shot, written outside the shot's run)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    record = logging.LogRecord(name, level, __file__, 0, message, None, None)
    with open(path, "a", encoding="utf-8") as f:
        f.write(logging.Formatter(LOG_FORMAT).format(record) + "\n")


class _JobProgress:
    """``progress_factory`` for :func:`run_shot`: events (rate-limited) and log lines
    every 10%."""

    def __init__(self, job: dict, emit: Callable | None):
        self.job, self.emit = job, emit
        self._sent = 0.0

    def __call__(self, prim: str):
        decile = [-1]
        t0 = time.perf_counter()

        def progress(done: int, total: int) -> None:
            now = time.perf_counter()
            d = int(10 * done / max(total, 1))
            if d != decile[0] or done >= total:
                decile[0] = d
                log.info("%s %d/%d frames %.1fs", prim, done, total, now - t0)
            if self.emit is not None and (done >= total or now - self._sent >= 1 / EVENT_RATE):
                self._sent = now
                self.emit({"event": "frames", "id": self.job["id"], "prim": prim,
                           "done": int(done), "total": int(total)})

        return progress


def _ok_message(report: dict) -> str:
    parts = []
    resumed = (report.get("checkpoint") or {}).get("resumed_at")
    if resumed is not None:
        parts.append(f"resumed from the checkpoint at frame {resumed:g}")
    warnings = sum(len(c.get("warnings", [])) for c in report.get("characters", []))
    unconverged = sum(1 for c in report.get("characters", [])
                      for ok in c.get("converged", []) if not ok)
    if warnings:
        parts.append(f"{warnings} warning(s) in the report")
    if unconverged:
        parts.append(f"{unconverged} unconverged frame(s)")
    return "; ".join(parts)


def run_shot_job(job: dict, emit: Callable | None = None, attempt: int = 1) -> dict:
    """Run a shot job; returns its summary entry (``ok`` or ``failed``).

    ``emit(event)`` gets ``{"event": "frames", "id", "prim", "done", "total"}`` as the
    frames go. Raises :class:`Terminated` (after a log line) when SIGTERM stops it.
    """
    from pipeline.shot.run import run_shot

    t0 = time.perf_counter()
    out = job.get("output")
    with shot_log(job["log"]):
        log.info("=== %s: attempt %d on %s (pid %d)", job["label"], attempt,
                 socket.gethostname(), os.getpid())
        try:
            shot = shot_from_job(job)
            if attempt > 1 and up_to_date(shot):  # the attempt before finished its output
                log.info("%s: the output is up to date: an earlier attempt finished it",
                         job["label"])
                report = json.loads(report_path(shot.output).read_text())
            else:
                with signals_unwrapped():  # a kernel's call cut by SIGTERM is SIGTERM
                    report = run_shot(shot, progress_factory=_JobProgress(job, emit))
        except SecondaryError as err:
            log.error("%s: failed: %s", job["label"], err)
            return entry(job["shot"], "failed", out, message=str(err), log=job["log"],
                         wall_s=round(time.perf_counter() - t0, 3), attempts=attempt)
        except Terminated:
            log.warning("%s: stopped by SIGTERM: the checkpoint (if any) is kept and no "
                        "temporary file is left; rerun the batch to resume", job["label"])
            raise
        except Exception as err:  # a bug: say so, keep the traceback in the log
            log.exception("%s: internal error", job["label"])
            return entry(job["shot"], "failed", out, log=job["log"],
                         message=f"internal error {type(err).__name__}: {err} (traceback in "
                                 f"{job['log']})", wall_s=round(time.perf_counter() - t0, 3),
                         attempts=attempt)
        wall = round(time.perf_counter() - t0, 3)
        log.info("%s: ok in %.1fs: wrote %s", job["label"], wall, report["output"])
    return entry(job["shot"], "ok", report["output"], report["frames"], _ok_message(report),
                 wall_s=wall, ms_per_frame=ms_per_frame(report), log=job["log"],
                 attempts=attempt)


def run_preview_job(job: dict, emit: Callable | None = None) -> dict:
    """Render a shot's contact sheet; returns ``{"preview", "preview_status",
    "preview_message"}`` for its summary entry."""
    from .contact import contact_sheet

    with shot_log(job["log"]):
        try:
            with signals_unwrapped():
                path = contact_sheet(job["cache"], job["out"])
        except SecondaryError as err:
            log.error("%s: preview failed: %s", job["label"], err)
            return {"preview": None, "preview_status": "failed", "preview_message": str(err)}
        except Terminated:
            log.warning("%s: preview stopped by SIGTERM", job["label"])
            raise
        except Exception as err:
            log.exception("%s: preview: internal error", job["label"])
            return {"preview": None, "preview_status": "failed",
                    "preview_message": f"internal error {type(err).__name__}: {err}"}
        log.info("%s: contact sheet %s", job["label"], path)
    return {"preview": str(path), "preview_status": "ok", "preview_message": ""}
