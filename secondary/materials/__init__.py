"""Per-element hyperelastic energy kernels on deformation gradients.

Each material is a frozen dataclass with ``energy(F) -> (t,)``, ``gradient(F) -> (t, 3, 3)``
and ``hessian(F, project=True) -> (t, 9, 9)`` over a batch ``F : (t, 3, 3)``; Hessians use
the row-major ``vec(F) = F.reshape(t, 9)``. Energies are densities per unit rest volume
(Pa = J/m^3 with stiffnesses in Pa).
"""

from .arap import ARAP
from .base import Material, lame, project_psd, svd_rv
from .corotated import FixedCorotated
from .linear import Linear
from .neohookean import StableNeoHookean

__all__ = [
    "Material",
    "lame",
    "svd_rv",
    "project_psd",
    "Linear",
    "ARAP",
    "FixedCorotated",
    "StableNeoHookean",
]
