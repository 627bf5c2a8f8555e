"""Which element kernels run: compiled (numba) or numpy, and on how many threads.

``SECONDARY_KERNELS`` picks the path when ``secondary`` is imported: ``numba`` (the
compiled per-element kernels, an error if numba cannot be imported), ``numpy`` (the
vectorised definitions in :mod:`secondary.materials`, always there) or ``auto``
(default: numba when it imports, else numpy, with one log line saying so).
:func:`use_kernels` switches at run time (tests hold the two paths to each other).

Threads: the compiled element loops run on ``threads`` threads (numba's ``prange``;
default 1, like the BLAS). Every element's result is computed by one thread into its own
slot and every sum over elements is then taken in element order, so results are
bit-identical for any thread count on one build.
"""

from __future__ import annotations

import logging
import os

__all__ = ["KERNELS_ENV", "KERNEL_CHOICES", "numba_available", "active_kernels",
           "use_kernels", "set_threads", "kernel_threads", "numba_version"]

log = logging.getLogger(__name__)

#: the environment variable that picks the kernels
KERNELS_ENV = "SECONDARY_KERNELS"
#: its values
KERNEL_CHOICES = ("auto", "numba", "numpy")

_state = {"kernels": None, "threads": 1, "numba": None}


def _import_numba():
    if _state["numba"] is None:
        try:
            import numba
            numba.set_num_threads(min(_state["threads"], numba.config.NUMBA_NUM_THREADS))
            _state["numba"] = numba
        except Exception as err:  # no wheel for this platform, a broken llvmlite
            _state["numba"] = False
            _state["numba_error"] = err
    return _state["numba"] or None


def numba_available() -> bool:
    """Whether numba imports here."""
    return _import_numba() is not None


def numba_version() -> str | None:
    """numba's version, None where it does not import."""
    nb = _import_numba()
    return None if nb is None else nb.__version__


def use_kernels(name: str = "auto") -> str:
    """Select ``"numba"``, ``"numpy"`` or ``"auto"``; returns the one now active.

    Raises
    ------
    ValueError
        For another name.
    ImportError
        For ``"numba"`` where numba does not import (with numba's own error).
    """
    if name not in KERNEL_CHOICES:
        raise ValueError(f"{KERNELS_ENV} must be one of {', '.join(KERNEL_CHOICES)}, "
                         f"got {name!r}")
    if name == "numpy":
        _state["kernels"] = "numpy"
    elif numba_available():
        _state["kernels"] = "numba"
    elif name == "numba":
        raise ImportError(f"{KERNELS_ENV}=numba but numba does not import: "
                          f"{_state.get('numba_error')}")
    else:
        log.info("numba does not import (%s): the numpy element kernels are used",
                 _state.get("numba_error"))
        _state["kernels"] = "numpy"
    return _state["kernels"]


def active_kernels() -> str:
    """``"numba"`` or ``"numpy"``: the element kernels in use."""
    if _state["kernels"] is None:
        use_kernels(os.environ.get(KERNELS_ENV, "auto").strip().lower() or "auto")
    return _state["kernels"]


def set_threads(n: int) -> int:
    """Run the compiled element loops on ``n`` threads (at least 1, at most numba's
    ``NUMBA_NUM_THREADS``); returns the count set. A no-op on the numpy path."""
    n = int(n)
    if n < 1:
        raise ValueError(f"threads must be at least 1, got {n}")
    nb = _import_numba()
    if nb is not None:
        n = min(n, nb.config.NUMBA_NUM_THREADS)
        nb.set_num_threads(n)
    _state["threads"] = n
    return n


def kernel_threads() -> int:
    """Threads the compiled element loops run on."""
    return _state["threads"]
