"""Compiled (numba) element kernels, and the choice between them and the numpy path.

``selection`` (no numba import: which kernels, how many threads), ``material_codes``
(a material as a kernel code and per-element parameters), and, imported only where
numba is, ``svd3`` (3x3 SVD), ``densities`` (each material's value, stress and
Hessian on one element) and ``tets`` (the element loops); ``warmup`` compiles them ahead
of a farm's first frame. See docs/kernels.md.
"""

from .material_codes import kernel_material
from .selection import (KERNEL_CHOICES, KERNELS_ENV, active_kernels, kernel_threads,
                        numba_available, numba_version, set_threads, use_kernels)
from .warmup import warm_up

__all__ = ["KERNELS_ENV", "KERNEL_CHOICES", "active_kernels", "use_kernels",
           "numba_available", "numba_version", "set_threads", "kernel_threads",
           "kernel_material", "warm_up"]
