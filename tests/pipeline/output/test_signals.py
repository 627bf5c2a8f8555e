"""SIGTERM and Ctrl-C while a compiled kernel runs: the signal's own exception, not a
``SystemError`` (stop 17's CI: a farm task pre-empted inside ``energies_forces`` exited 1)."""

import os
import signal

import numpy as np
import pytest

from pipeline.output.signals import (Terminated, signal_behind, signals_unwrapped,
                                     sigterm_raises)


def wrapped_in_kernel(sig: BaseException) -> SystemError:
    """What numba's dispatcher raises when a handler's exception is pending in its call."""
    try:
        try:
            raise sig
        except BaseException as inner:
            raise SystemError("<function _numba_unpickle> returned a result with an "
                              "exception set") from inner
    except SystemError as middle:
        try:
            raise SystemError("CPUDispatcher(f) returned a result with an exception set") \
                from middle
        except SystemError as outer:
            return outer


@pytest.mark.parametrize("sig", [Terminated("terminated by signal SIGTERM"),
                                 KeyboardInterrupt()])
def test_a_signal_two_errors_deep_comes_out_as_itself(sig):
    assert signal_behind(wrapped_in_kernel(sig)) is sig
    with pytest.raises(type(sig)):
        with signals_unwrapped():
            raise wrapped_in_kernel(sig)


def test_other_errors_pass_unchanged():
    assert signal_behind(SystemError("a real bug")) is None
    with pytest.raises(SystemError, match="a real bug"):
        with signals_unwrapped():
            raise SystemError("a real bug")
    with pytest.raises(ValueError):
        with signals_unwrapped():
            raise ValueError("not a signal")


def test_sigterm_inside_a_compiled_kernel_raises_terminated():
    from secondary.kernels.selection import active_kernels
    if active_kernels() != "numba":
        pytest.skip("the compiled kernels are not active (numba missing or switched off)")
    from secondary.kernels.tets import energies_forces

    rng = np.random.default_rng(0)
    t = 2000
    x = rng.random((4 * t, 3))
    T = np.arange(4 * t, dtype=np.int64).reshape(t, 4)
    G, vol, p = rng.random((t, 4, 3)), np.ones(t), np.ones(t)
    energies_forces(x, T, G, vol, 1, p, p)
    previous = signal.signal(signal.SIGALRM, lambda s, f: os.kill(os.getpid(), signal.SIGTERM))
    try:
        for trial in range(20):  # the signal lands at different points of the calls
            with pytest.raises(Terminated):
                with sigterm_raises():
                    # armed once the handler is in place: armed before it, a slow machine
                    # took the 0.1 ms to get there and the default action ended pytest
                    signal.setitimer(signal.ITIMER_REAL, 1e-4 + 3e-5 * trial)
                    for _ in range(100_000):
                        energies_forces(x, T, G, vol, 1, p, p)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
