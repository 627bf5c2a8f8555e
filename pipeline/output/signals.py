"""SIGTERM as an exception, and sections that a signal must not cut in two.

A farm pre-empts a task with SIGTERM (then SIGKILL a little later). Python's default for
SIGTERM ends the process at once, leaving temporary files behind; here it becomes
:class:`Terminated`, raised in the main thread like ``KeyboardInterrupt`` for SIGINT, so
the same cleanup runs: temporary files are removed, the previous output and report stay
as they were, and the last checkpoint is kept. :func:`deferred_signals` holds SIGTERM
and SIGINT back while a few renames that belong together happen (the cache and its
report), then delivers them.

A signal can also reach Python while a compiled kernel (numba) runs a little Python of its
own: the handler's exception then comes out of the kernel's call as a ``SystemError``
("returned a result with an exception set") whose cause is the :class:`Terminated` or
``KeyboardInterrupt``. :func:`signals_unwrapped` turns that back into the signal's own
exception, so that a pre-empted farm task still ends with exit code 143 and its cleanup.
"""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["Terminated", "sigterm_raises", "deferred_signals", "signals_unwrapped",
           "signal_behind", "EXIT_TERMINATED"]

#: exit code of a process ended by SIGTERM (128 + 15, the shell's convention)
EXIT_TERMINATED = 128 + signal.SIGTERM

_HELD = (signal.SIGTERM, signal.SIGINT)


class Terminated(BaseException):
    """SIGTERM arrived (a ``BaseException``, like ``KeyboardInterrupt``: ``except
    Exception`` does not swallow it)."""


def _raise_terminated(signum, frame):
    raise Terminated(f"terminated by signal {signal.Signals(signum).name}")


def signal_behind(err: BaseException) -> BaseException | None:
    """The :class:`Terminated` or ``KeyboardInterrupt`` in ``err``'s chain of causes
    (``err`` itself included), or None."""
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, (Terminated, KeyboardInterrupt)):
            return err
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return None


@contextlib.contextmanager
def signals_unwrapped():
    """Within the block, a ``SystemError`` caused by a signal's exception (a compiled
    kernel's call interrupted) is raised as that exception again; any other error passes
    as it is."""
    try:
        yield
    except SystemError as err:
        sig = signal_behind(err)
        if sig is None:
            raise
        raise type(sig)(*sig.args) from None


@contextlib.contextmanager
def sigterm_raises():
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread (also
    where a compiled kernel's call wrapped it: :func:`signals_unwrapped`).

    Does nothing outside the main thread (Python delivers signals only there; a Dask
    worker's tasks run in threads, and Dask handles its own signals).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        with signals_unwrapped():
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
