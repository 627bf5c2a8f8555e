"""Batches: many shots from one YAML file as independent jobs, on local worker processes
or a Dask cluster.

==============  ======================================================================
module          what it does
==============  ======================================================================
``config``      the batch file: `load_batch`, the deep merge of ``common``
``plan``        shots to jobs: validation, up-to-date skips, longest first
``job``         one job as a worker runs it: `run_shot_job`, `run_preview_job`, logs
``backend``     the backends' one interface, worker counts, BLAS threads
``local``       `LocalBackend`: a supervisor over worker processes
``worker``      the local worker process (``python -m pipeline.batch.worker``)
``dask``        `DaskBackend`: tasks on a ``distributed`` cluster or a LocalCluster
``contact``     `contact_sheet`: first, middle and last frames of a shot
``progress``    `BatchProgress`: bars on a terminal, timestamped lines in logs
``summary``     ``<stem>.summary.json`` and the table
``run``         `run_batch`, `check_batch` and `make_backend`
==============  ======================================================================
"""

from .backend import BACKENDS, DEFAULT_RETRIES
from .config import BATCH_KEYS, BatchConfig, is_batch_file, load_batch, merge_common
from .run import BatchOutcome, check_batch, make_backend, run_batch
from .summary import summary_path

__all__ = ["BACKENDS", "BATCH_KEYS", "DEFAULT_RETRIES", "BatchConfig", "BatchOutcome",
           "check_batch", "is_batch_file", "load_batch", "make_backend", "merge_common",
           "run_batch", "summary_path"]
