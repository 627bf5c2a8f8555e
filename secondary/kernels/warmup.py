"""Compile (or load from the cache) every kernel a solve uses, once, before the first
frame: for a farm image or a fresh worker (docs/kernels.md)."""

from __future__ import annotations

import time

import numpy as np

from .selection import active_kernels, kernel_threads, set_threads

__all__ = ["warm_up", "warm_up_reduced"]


def warm_up(threads: int = 1) -> float:
    """Run every compiled loop of a solve once on one tet, with ``threads`` threads
    (the serial and the threaded loops are compiled apart), with the argument types
    :class:`secondary.ElasticEnergy` passes them (the material code is a run-time
    value: one compile serves every material). Returns the seconds it took (the compile
    on a fresh machine, the cache load otherwise); 0 where the numpy kernels are active."""
    if active_kernels() != "numba":
        return 0.0
    from .tets import element_hessians, energies, energies_forces, scatter_sum, step_cubics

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
    step_cubics(x, x, T, G, np.zeros(1, dtype=np.bool_), 0.1)  # the inversion-free step
    scatter_sum(np.zeros(1, dtype=np.int64), np.ones(1), 1)  # the Hessian's assembly
    warm_up_reduced()
    return time.perf_counter() - t0


def warm_up_reduced() -> float:
    """Compile (or load) the reduced fast path's kernels (the local-global loop, the
    inverted-element pass) on a problem of one cluster; returns the seconds it took (0
    where the numpy kernels are active)."""
    if active_kernels() != "numba":
        return 0.0
    from ..subspace.rotations import HORN_MAP, ROTATION_MAP
    from .local_global import local_global_solve, polar_rotation, rig_frame_terms
    from .orientation import inverted_mask

    t0 = time.perf_counter()
    x = np.array([[0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    inverted_mask(x, np.array([[0, 1, 2, 3]], dtype=np.int64), x, np.zeros(1))
    Z, H = np.zeros((1, 3)), np.zeros((1, 3))
    rig_frame_terms(np.zeros((1, 1, 3)), np.eye(3)[None].copy(), np.ones(1), 1e-3)
    polar_rotation(np.eye(3))
    for system in (np.eye(1), np.eye(1, dtype=np.float32)):  # SYSTEM_SINGLE_ABOVE's two
        Hs = H.astype(system.dtype)  # the cluster matrix in the system's precision
        local_global_solve(Z, Hs, np.eye(3)[None].copy(), np.array([[1.0, 0, 0, 0]]),
                           Z.copy(), 1.0, system, np.eye(3), Z.copy(), HORN_MAP,
                           ROTATION_MAP, 2, 1e-6, False, 2, 1.0)
    return time.perf_counter() - t0
