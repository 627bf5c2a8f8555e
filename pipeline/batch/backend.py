"""The one interface of the batch backends, and what they share: worker counts and BLAS
threads.

A backend runs a list of jobs (:mod:`pipeline.batch.plan`) and tells an :class:`Events`
listener what happens::

    backend = make_backend("local", workers=2)       # pipeline.batch.run; or "dask"
    backend.run(jobs, events)

``run`` returns when every job has a result, and calls ``events.finished(job, result)``
once per job (a shot job's result is its summary entry; a preview job's is its
``preview`` fields). A shot job whose result is ``ok`` and that has a ``preview`` job
runs that job afterwards (a dependency). Jobs start in the order given (longest first).
"""

from __future__ import annotations

import os
from typing import Protocol

from pipeline import BLAS_THREADS

__all__ = ["Backend", "Events", "BACKENDS", "available_cores", "default_workers",
           "blas_environment", "DEFAULT_RETRIES"]

#: names of the backends
BACKENDS = ("local", "dask")
#: times a lost worker's job is run again
DEFAULT_RETRIES = 2
_BLAS_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                   "NUMBA_NUM_THREADS")


class Events(Protocol):
    """What a backend reports while it runs."""

    def started(self, job: dict, attempt: int) -> None: ...

    def frames(self, job: dict, prim: str, done: int, total: int) -> None: ...

    def retrying(self, job: dict, reason: str) -> None: ...

    def finished(self, job: dict, result: dict) -> None: ...


class Backend(Protocol):
    """Runs jobs on workers (see the module docstring)."""

    name: str
    workers: int

    def run(self, jobs: list, events: Events) -> None: ...


def available_cores() -> int:
    """Cores this process may use (its CPU affinity, which containers and farm slots
    restrict; else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_workers(n_jobs: int, cores: int | None = None) -> int:
    """One worker per core, no more than there are jobs, at least one."""
    cores = cores or available_cores()
    return max(1, min(cores, n_jobs))


def blas_environment(workers: int, cores: int | None = None) -> dict:
    """BLAS and numba thread counts for each of ``workers`` processes on ``cores``: no
    more threads than cores altogether, and no more per process than the environment's
    ``OPENBLAS_NUM_THREADS`` (the project's default: :data:`pipeline.BLAS_THREADS`)."""
    cores = cores or available_cores()
    try:
        cap = int(os.environ.get("OPENBLAS_NUM_THREADS", BLAS_THREADS))
    except ValueError:
        cap = int(BLAS_THREADS)
    threads = max(1, min(max(cap, 1), cores // max(workers, 1)))
    return {name: str(threads) for name in _BLAS_VARIABLES}
