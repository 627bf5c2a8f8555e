"""The Dask backend: shots as tasks on a ``distributed`` cluster.

With ``scheduler`` (``tcp://host:8786``) the jobs go to that running cluster: every worker
must see the same files at the same paths (a shared file system, as on any render farm)
and have ``secondary`` installed. Without one, a :class:`distributed.LocalCluster` of
``workers`` worker processes (one thread each, BLAS threads set as the local backend sets
them) is started for the batch and closed after it.

Each shot is a task (:func:`_shot_task`, which runs :func:`pipeline.batch.job.run_shot_job`
in the worker) with the shot's cost as its priority, so the longest start first; a
preview is a task that depends on its shot's. A worker that dies mid-shot (SIGKILL, out
of memory) is the scheduler's to recover: it runs the task again on another worker (up to
``distributed.scheduler.allowed-failures`` times, set to ``retries`` for a LocalCluster),
and the shot resumes from its checkpoint. ``retries`` also reruns a task that raised.
Progress comes back as worker events on the topic :data:`TOPIC`.

Needs the ``farm`` extra: ``pip install 'secondary[farm]'``.
"""

from __future__ import annotations

import logging
import queue
import time

from pipeline.errors import InputError

from .backend import DEFAULT_RETRIES, Events, blas_environment
from .job import run_preview_job, run_shot_job
from .plan import entry

__all__ = ["DaskBackend", "TOPIC"]

log = logging.getLogger(__name__)

#: the worker-event topic progress comes back on
TOPIC = "secondary-batch"
#: seconds between looks at the futures
POLL_S = 0.2


def _emit(event: dict) -> None:
    from distributed import get_worker

    try:
        get_worker().log_event(TOPIC, event)
    except ValueError:  # not in a worker (called directly)
        pass


def _shot_task(job: dict) -> dict:
    """A shot job in a Dask worker."""
    return run_shot_job(job, _emit)


def _preview_task(job: dict, shot_result: dict | None) -> dict:
    """A preview job in a Dask worker, after its shot (``shot_result`` None: the shot was
    skipped as up to date)."""
    if shot_result is not None and shot_result.get("status") != "ok":
        return {"preview": None, "preview_status": "skipped",
                "preview_message": "the shot did not run"}
    return run_preview_job(job, _emit)


def _import_distributed():
    try:
        import distributed
    except ImportError as err:
        raise InputError(f"the dask backend needs distributed ({err}): pip install "
                         "'secondary[farm]'", key="--backend") from None
    return distributed


class DaskBackend:
    """Jobs as tasks on a Dask cluster (see the module docstring).

    Parameters
    ----------
    workers : int
        Worker processes of the LocalCluster (ignored with ``scheduler``).
    scheduler : str or None
        Address of a running scheduler.
    retries : int
        Times a task is run again.
    """

    name = "dask"

    def __init__(self, workers: int, scheduler: str | None = None,
                 retries: int = DEFAULT_RETRIES):
        self.workers = int(workers)
        self.scheduler = scheduler
        self.retries = int(retries)

    def _client(self, distributed):
        import dask

        if self.scheduler is not None:
            try:
                client = distributed.Client(self.scheduler, timeout="20s")
            except (OSError, TimeoutError) as err:
                raise InputError(f"cannot reach the Dask scheduler at {self.scheduler}: "
                                 f"{err}", key="--scheduler") from None
            self.workers = len(client.scheduler_info().get("workers", {})) or self.workers
            return client, None
        with dask.config.set({"distributed.scheduler.allowed-failures": self.retries}):
            cluster = distributed.LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=logging.ERROR,
                env=blas_environment(self.workers))
        return distributed.Client(cluster), cluster

    def run(self, jobs: list, events: Events) -> None:
        """Run ``jobs`` (see :mod:`pipeline.batch.backend`)."""
        distributed = _import_distributed()
        quiet = logging.getLogger("distributed")
        level = quiet.level
        if not log.isEnabledFor(logging.INFO):  # the scheduler's chatter only with -v
            quiet.setLevel(logging.WARNING)
        try:
            self._run(distributed, jobs, events)
        finally:
            quiet.setLevel(level)

    def _run(self, distributed, jobs: list, events: Events) -> None:
        client, cluster = self._client(distributed)
        inbox: queue.Queue = queue.Queue()
        self._started = set()
        try:
            client.subscribe_topic(TOPIC, lambda ev: inbox.put(ev[1]))
            futures, by_id = {}, {(j["kind"], j["id"]): j for j in jobs}
            by_id.update({("preview", j["id"]): j["preview"] for j in jobs
                          if j["kind"] == "shot" and j.get("preview")})
            n = len(jobs)
            for rank, job in enumerate(jobs):
                if job["kind"] == "shot":
                    f = client.submit(_shot_task, job, key=f"secondary-shot-{job['id']}-"
                                      f"{time.time_ns()}", retries=self.retries, pure=False,
                                      priority=n - rank)
                    futures[f] = job
                    if job.get("preview"):
                        p = client.submit(_preview_task, job["preview"], f, retries=0,
                                          pure=False, priority=-1)
                        futures[p] = job["preview"]
                else:
                    p = client.submit(_preview_task, job, None, retries=0, pure=False,
                                      priority=-1)
                    futures[p] = job
            pending = set(futures)
            while pending:
                try:
                    done, pending = distributed.wait(pending, timeout=POLL_S,
                                                     return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = set()
                self._drain(inbox, by_id, events)
                for f in done:
                    events.finished(futures[f], self._result(f, futures[f]))
            self._drain(inbox, by_id, events)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    def _drain(self, inbox: queue.Queue, by_id: dict, events: Events) -> None:
        while True:
            try:
                ev = inbox.get_nowait()
            except queue.Empty:
                return
            job = by_id.get(("shot", ev.get("id")))
            if job is not None and ev.get("event") == "frames":
                if job["id"] not in self._started:
                    self._started.add(job["id"])
                    events.started(job, 1)
                events.frames(job, ev["prim"], ev["done"], ev["total"])

    def _result(self, future, job: dict) -> dict:
        """A finished future's result, or a failed entry naming what happened."""
        try:
            return future.result()
        except Exception as err:  # KilledWorker after the allowed failures, or a bug
            message = f"{type(err).__name__}: {err}"
            if job["kind"] == "preview":
                return {"preview": None, "preview_status": "failed",
                        "preview_message": message}
            return entry(job["shot"], "failed", job.get("output"), log=job["log"],
                         message=f"{message}; see {job['log']}")
