"""The USD shot pipeline of ``secondary``: configs, caches in and out, runs, reports.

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
