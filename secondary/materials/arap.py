"""As-rigid-as-possible energy: psi = k/2 |F - R|_F^2 = k/2 sum_i (sigma_i - 1)^2."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..tolerances import PAIR_SUM_FLOOR
from .base import Material
from .eigensystem import eigensystem_hessian, floored_pair_sum
from .parameters import as_parameter, check_F, per_element
from .svd import svd_rv

__all__ = ["ARAP"]


@dataclass(frozen=True, eq=False)
class ARAP(Material):
    """As-rigid-as-possible (co-rotational shear only) energy.

    ``psi = k/2 |F - R|_F^2 = k/2 sum_i (sigma_i - 1)^2`` with ``R = U V^T`` from the
    rotation-variant SVD (``det R = +1``, sigma_3 < 0 for inverted elements). The gradient
    is ``k (F - R)`` wherever the SVD is non-degenerate, inverted elements included.

    The Hessian is ``k (I - dR/dF)``: eigenvalue k on the three scaling and three flip
    modes and ``k (1 - 2 / (sigma_i + sigma_j))`` on the twist modes. It is unbounded where
    sigma_i + sigma_j = 0 (R is not differentiable there: an element the rig collapses,
    a joint scaled to zero); there the exact Hessian takes its value at
    ``|sigma_i + sigma_j| = PAIR_SUM_FLOOR`` (finite, strongly indefinite, so Newton's
    projection handles it), and the projected Hessian is finite everywhere (those twist
    eigenvalues clamp to 0).

    Parameters
    ----------
    k : float or (t,) float
        Stiffness in Pa, >= 0 (k = 2 mu matches the shear response of linear elasticity).
    """

    k: float | np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "k", as_parameter(self.k, "k", nonnegative=True))

    def energy(self, F):
        """Energy density psi : (t,) in Pa for F : (t, 3, 3)."""
        F = check_F(F)
        k = per_element(self.k, F.shape[0], "k")
        _, S, _ = svd_rv(F)
        return 0.5 * k * ((S - 1.0) ** 2).sum(axis=1)

    def gradient(self, F):
        """First Piola-Kirchhoff stress k (F - R) : (t, 3, 3) in Pa."""
        F = check_F(F)
        k = per_element(self.k, F.shape[0], "k")
        U, _, Vt = svd_rv(F)
        return k[:, None, None] * (F - U @ Vt)

    def hessian(self, F, project=True):
        """Hessian : (t, 9, 9) in Pa, row-major vec(F), from the analytic eigensystem."""
        F = check_F(F)
        t = F.shape[0]
        k = per_element(self.k, t, "k")
        U, S, Vt = svd_rv(F)
        A = k[:, None, None] * np.eye(3)
        flip = np.repeat(k[:, None], 3, axis=1)
        pair_sum = np.stack([S[:, 1] + S[:, 2], S[:, 2] + S[:, 0], S[:, 0] + S[:, 1]], axis=1)
        if project:
            # 1 - 2/s < 0 for s < 2, so the clamp is 0 there; no division by ~0
            safe = np.maximum(pair_sum, 2.0)
            twist = k[:, None] * (1.0 - 2.0 / safe)
        else:
            twist = k[:, None] * (1.0 - 2.0 / floored_pair_sum(pair_sum, PAIR_SUM_FLOOR))
        return eigensystem_hessian(U, Vt, A, twist, flip, project)
