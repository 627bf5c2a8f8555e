"""The USD shot pipeline of ``secondary``: configs, caches in and out, runs, reports.

Importing it sets ``OPENBLAS_NUM_THREADS=1`` unless it is set (when numpy has not been
imported yet): numpy's OpenBLAS and the system OpenBLAS under CHOLMOD each start a
thread pool, and on a 2-core machine the two pools slow each other down several times
over (the elephant scene: 136 ms a frame with one thread, 450 ms with the defaults).
"""

import os as _os

_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
