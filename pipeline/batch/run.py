"""``secondary batch``: run every shot of a batch file as an independent job, and
``secondary check BATCH.yaml``: validate every shot without simulating.

A batch survives a bad shot (it fails with its message, the others go on), a killed
worker (its shot runs again and resumes from its checkpoint) and a rerun (shots whose
output is up to date are skipped; ``force`` reruns them), and says what it did in
``<stem>.summary.json`` and a table. Per-shot logs go to ``<stem>.logs/`` beside the
batch file.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

from pipeline.output.signals import Terminated

from pipeline.errors import InputError
from pipeline.files.atomic import not_a_regular_file

from .backend import BACKENDS, DEFAULT_RETRIES, default_workers
from .config import BatchConfig, load_batch, load_batch_shot
from .job import append_log_line
from .plan import contact_sheet_path, entry, plan_batch
from .progress import BatchProgress
from .summary import counts, summary_path, summary_table, write_summary

__all__ = ["BatchOutcome", "run_batch", "check_batch", "log_dir_of", "make_backend"]

log = logging.getLogger(__name__)


def log_dir_of(batch: BatchConfig) -> Path:
    """``night.yaml`` -> ``night.logs/`` beside it."""
    return batch.path.with_name(batch.stem + ".logs")


@dataclass
class BatchOutcome:
    """What a batch did.

    Attributes
    ----------
    summary : dict
        The summary (as written).
    path : Path
        Where it was written.
    table : str
        The terminal table.
    interrupted : bool
        SIGTERM or Ctrl-C stopped the batch (its workers were stopped cleanly).
    """

    summary: dict
    path: Path
    table: str
    interrupted: bool = False

    @property
    def failed(self) -> int:
        """Shots that failed, and previews that failed."""
        return sum(1 for e in self.summary["shots"]
                   if e["status"] == "failed" or e.get("preview_status") == "failed")


def _merge(batch: BatchConfig, decided: dict, jobs: list, results: dict,
           interrupted: bool) -> list:
    """One entry per shot, in the batch file's order."""
    by_path = {j["shot"]: j for j in jobs if j["kind"] == "shot"}
    previews = {j["id"]: j for j in jobs if j["kind"] == "preview"}
    out = []
    for i, path in enumerate(batch.shots):
        key = str(path)
        if key in decided:
            e = dict(decided[key])
        elif ("shot", i) in results:
            e = dict(results[("shot", i)])
        else:
            job = by_path.get(key, {})
            why = "the batch was stopped before it finished (rerun the batch to resume)" \
                if interrupted else "no result"
            e = entry(path, "failed", job.get("output"), message=why, log=job.get("log"))
        preview = results.get(("preview", i))
        if preview is not None:
            e.update(preview)
        elif batch.preview:   # every row has the preview's keys, saying why there is none
            e.update(_no_preview(e, planned=i in previews or bool(by_path.get(key, {})
                                                                  .get("preview"))))
        out.append(e)
    return out


def _no_preview(e: dict, planned: bool) -> dict:
    """The preview keys of a row whose contact sheet was not made in this batch."""
    if e["status"] == "failed":
        why = "the shot failed: the preview did not run"
    elif e["status"] == "skipped" and e.get("output") and not planned:
        return {"preview": str(contact_sheet_path(e["output"])), "preview_status": "skipped",
                "preview_message": "the contact sheet is up to date"}
    elif planned:     # its preview job never ran or never reported
        why = "the preview did not run (the batch was stopped first)"
    else:
        why = "the shot did not run"
    return {"preview": None, "preview_status": "skipped", "preview_message": why}


def _log_outcomes(entries: list, ran: set) -> None:
    """One line in the log of every shot that did not run in this batch (it failed
    before running, was skipped, or the batch stopped first), so that every row's
    ``log`` exists and says what became of the shot this time."""
    for e in entries:
        if e["shot"] in ran or not e.get("log"):
            continue
        try:
            append_log_line(e["log"], logging.ERROR if e["status"] == "failed"
                            else logging.INFO, f"{e['shot']}: {e['status']} in this batch: "
                            f"{e.get('message') or '(no message)'}",
                            name=__name__)
        except OSError as err:  # the summary still says it all
            log.warning("cannot write the log %s: %s", e["log"], err.strerror or err)


def make_backend(name: str, workers: int | None = None, scheduler: str | None = None,
                 retries: int = DEFAULT_RETRIES, n_jobs: int = 1):
    """The backend called ``name`` ("local" or "dask").

    ``workers`` defaults to :func:`default_workers` of ``n_jobs``; ``scheduler`` (dask
    only) is the address of a running Dask scheduler, else a LocalCluster is started.
    """
    if name not in BACKENDS:
        raise InputError(f"unknown backend {name!r}: choose one of {', '.join(BACKENDS)}",
                         key="--backend")
    if scheduler is not None and name != "dask":
        raise InputError("--scheduler needs --backend dask", key="--scheduler")
    if workers is not None and workers < 1:
        raise InputError(f"must be at least 1, got {workers}", key="--workers")
    if retries < 0:
        raise InputError(f"must be at least 0, got {retries}", key="--retries")
    n = workers or default_workers(n_jobs)
    if name == "local":
        from .local import LocalBackend

        return LocalBackend(workers=n, retries=retries)
    from .dask import DaskBackend

    return DaskBackend(workers=n, scheduler=scheduler, retries=retries)


def run_batch(path, backend: str = "local", scheduler: str | None = None,
              workers: int | None = None, force: bool = False, summary=None,
              retries: int = DEFAULT_RETRIES, log_dir=None, stream=None,
              quiet: bool = False) -> BatchOutcome:
    """Run a batch file; returns what it did (the summary is written either way).

    Raises
    ------
    InputError
        The batch file itself is bad, or the backend's options are (exit code 2).
    """
    t0 = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    batch = load_batch(path)
    log_dir = Path(log_dir).resolve() if log_dir else log_dir_of(batch)
    out = Path(summary).resolve() if summary else summary_path(batch.path)
    for folder, what in ((log_dir, "the log folder (--log-dir)"),
                         (out.parent, "the summary's folder (--summary)")):
        near = folder  # a file in the way stops the batch before it runs, not after
        while not near.exists() and near != near.parent:
            near = near.parent
        if not near.is_dir():
            raise InputError(f"cannot make {what}: {near} is a file", path=folder)
    kind = not_a_regular_file(out)
    if kind is not None:  # refused before any shot runs, not after they all did
        raise InputError(f"the summary would replace {kind}: only a regular file is "
                         "replaced; give --summary another path (or remove it)", path=out)
    jobs, decided = plan_batch(batch, force, log_dir)
    n_run = sum(1 for j in jobs if j["kind"] == "shot")
    runner = make_backend(backend, workers=workers, scheduler=scheduler, retries=retries,
                          n_jobs=max(n_run, 1))
    # every shot of the batch counts: those decided before running are done already
    events = BatchProgress(len(batch.shots), stream=stream, quiet=quiet, done=len(decided))
    interrupted = False
    try:
        if jobs:
            runner.run(jobs, events)
    except (Terminated, KeyboardInterrupt):
        interrupted = True
    finally:
        events.close()
    entries = _merge(batch, decided, jobs, events.results, interrupted)
    _log_outcomes(entries, ran={str(batch.shots[k[1]]) for k in events.results
                                if k[0] == "shot"})
    data = {"batch": str(batch.path), "backend": runner.name, "workers": runner.workers,
            "scheduler": scheduler, "started": started,
            "wall_s": round(time.perf_counter() - t0, 3), "counts": counts(entries),
            "log_dir": str(log_dir), "interrupted": interrupted, "shots": entries}
    write_summary(out, data)
    labels = {str(p): batch.label(p) for p in batch.shots}
    return BatchOutcome(summary=data, path=out, table=summary_table(entries, labels),
                        interrupted=interrupted)


def check_batch(path) -> tuple[list, int]:
    """Validate every shot of a batch without simulating.

    Returns (lines to print, number of shots that fail their check). Raises InputError
    when the batch file itself is bad.
    """
    from pipeline.shot.check import check_config
    from pipeline.errors import SecondaryError

    batch = load_batch(path)
    lines = [f"batch {batch.path}: {len(batch.shots)} shot(s)"
             + (f", checkpoints every {batch.checkpoint_every} frames"
                if batch.checkpoint_every else "") + (", previews" if batch.preview else "")]
    failed, outputs = 0, {}
    for p in batch.shots:
        label = batch.label(p)
        try:
            shot = load_batch_shot(batch, p)
            out = Path(shot.output).resolve()
            if out in outputs:
                raise SecondaryError(f"{out} is also the output of {outputs[out]}: give each "
                                     "shot its own 'output'")
            outputs[out] = label
            shot_lines = check_config(shot)
        except SecondaryError as err:
            failed += 1
            lines.append(f"FAILED {label}: {err}")
            continue
        lines.append(f"ok     {label}" + shot_lines[0].partition(": ok")[2])
        lines += [f"       {line}" for line in shot_lines[1:]]
    lines.append(f"{len(batch.shots) - failed} of {len(batch.shots)} shot(s) ok")
    return lines, failed
