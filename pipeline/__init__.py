"""The USD shot pipeline of ``secondary``: configs, caches in and out, runs, reports.

``from pipeline import augment``: the in-process API on an open stage (:mod:`pipeline.api`,
``docs/api.md``), imported when first used.

Importing it sets ``OPENBLAS_NUM_THREADS=1`` unless it is set (when numpy has not been
imported yet). This is the project's one place for the BLAS thread setting: the command
line, the tests (``tests/conftest.py`` imports this package first) and the benchmarks all
get it from here. numpy's OpenBLAS and the system OpenBLAS under CHOLMOD each start a
thread pool, and on a 2-core machine the two pools slow each other down several times
over (the elephant scene: 136 ms a frame with one thread, 180 ms with two, 450 ms with
the defaults).
"""

import os as _os

#: BLAS threads per process unless the environment says otherwise
BLAS_THREADS = "1"

_os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)

#: the in-process API (``docs/api.md``), imported on first use: ``import pipeline`` stays
#: cheap and imports no pxr, ``from pipeline import augment`` imports it then
_LAZY = {"augment": "pipeline.api", "augment_with_report": "pipeline.api",
         "Cancelled": "pipeline.api"}

__all__ = ["BLAS_THREADS", "augment", "augment_with_report", "Cancelled"]


def __getattr__(name: str):
    # a string import at first access: by then this package is initialised, so the API's
    # own imports of pipeline modules are no import loop
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'pipeline' has no attribute {name!r}")
