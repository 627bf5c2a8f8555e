"""Compile (or load from the cache) every kernel a solve uses, once, before the first
frame: for a farm image or a fresh worker (docs/kernels.md)."""

from __future__ import annotations

import time

import numpy as np

from .selection import active_kernels, kernel_threads, set_threads

__all__ = ["warm_up"]


def warm_up(threads: int = 1) -> float:
    """Run every compiled loop of a solve once on one tet, with ``threads`` threads
    (the serial and the threaded loops are compiled apart), with the argument types
    :class:`secondary.ElasticEnergy` passes them (the material code is a run-time
    value: one compile serves every material). Returns the seconds it took (the compile
    on a fresh machine, the cache load otherwise); 0 where the numpy kernels are active."""
    if active_kernels() != "numba":
        return 0.0
    from .tets import element_hessians, energies, energies_forces

    t0 = time.perf_counter()
    x = np.array([[0.0, 0, 0], [1.01, 0, 0], [0, 1.01, 0], [0, 0, 1.01]])
    T = np.array([[0, 1, 2, 3]], dtype=np.int64)
    G = np.array([[[-1.0, -1, -1], [1, 0, 0], [0, 1, 0], [0, 0, 1]]])
    vol = np.array([1.0 / 6.0])
    p = np.array([1.0])
    before = kernel_threads()
    set_threads(threads)
    try:
        energies_forces(x, T, G, vol, 1, p, p)
        energies(x, T, G, vol, 1, p, p)
        element_hessians(x, T, G, vol, 1, p, p, True)
    finally:
        set_threads(before)
    return time.perf_counter() - t0
