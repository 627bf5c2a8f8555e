"""SIGTERM as an exception, and sections that a signal must not cut in two.

A farm pre-empts a task with SIGTERM (then SIGKILL a little later). Python's default for
SIGTERM ends the process at once, leaving temporary files behind; here it becomes
:class:`Terminated`, raised in the main thread like ``KeyboardInterrupt`` for SIGINT, so
the same cleanup runs: temporary files are removed, the previous output and report stay
as they were, and the last checkpoint is kept. :func:`deferred_signals` holds SIGTERM
and SIGINT back while a few renames that belong together happen (the cache and its
report), then delivers them.
"""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["Terminated", "sigterm_raises", "deferred_signals", "EXIT_TERMINATED"]

#: exit code of a process ended by SIGTERM (128 + 15, the shell's convention)
EXIT_TERMINATED = 128 + signal.SIGTERM

_HELD = (signal.SIGTERM, signal.SIGINT)


class Terminated(BaseException):
    """SIGTERM arrived (a ``BaseException``, like ``KeyboardInterrupt``: ``except
    Exception`` does not swallow it)."""


def _raise_terminated(signum, frame):
    raise Terminated(f"terminated by signal {signal.Signals(signum).name}")


@contextlib.contextmanager
def sigterm_raises():
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread.

    Does nothing outside the main thread (Python delivers signals only there; a Dask
    worker's tasks run in threads, and Dask handles its own signals).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def deferred_signals():
    """Hold SIGTERM and SIGINT back during the block; one that arrived is delivered
    (and its handler runs) right after it. A no-op outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
