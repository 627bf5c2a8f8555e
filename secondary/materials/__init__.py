"""Per-element hyperelastic energy kernels on deformation gradients.

Each material is a frozen dataclass with ``energy(F) -> (t,)``, ``gradient(F) -> (t, 3, 3)``
and ``hessian(F, project=True) -> (t, 9, 9)`` over a batch ``F : (t, 3, 3)``; Hessians use
the row-major ``vec(F) = F.reshape(t, 9)``. Energies are densities per unit rest volume
(Pa = J/m^3 with stiffnesses in Pa).

The kernels they share each have a module: ``svd`` (rotation-variant SVD), ``jacobi``
(its vectorised rotations), ``psd`` (positive semi-definite projection), ``eigensystem``
(Hessians from the analytic eigensystem), ``determinant`` (det F and its derivatives),
``parameters`` (validation and blockwise evaluation).
"""

from .arap import ARAP
from .base import Material, lame
from .corotated import FixedCorotated
from .linear import Linear
from .neohookean import StableNeoHookean
from .psd import project_psd
from .svd import svd_rv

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
