"""Fixed corotated elasticity (Stomakhin et al. 2012): psi = mu |F - R|^2 + lam/2 (J - 1)^2."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..tolerances import PAIR_SUM_FLOOR
from .base import Material
from .determinant import cofactor, det3
from .eigensystem import eigensystem_hessian, floored_pair_sum
from .parameters import as_parameter, check_F, per_element
from .svd import svd_rv

__all__ = ["FixedCorotated"]

# floor for sigma_i + sigma_j in the projected twist eigenvalue (see hessian)
_TINY_PAIR = 1e-150


@dataclass(frozen=True, eq=False)
class FixedCorotated(Material):
    """Fixed corotated energy of Stomakhin, Howes, Schroeder and Teran (2012).

    ``psi = mu |F - R|_F^2 + lam/2 (J - 1)^2 = mu sum_i (sigma_i - 1)^2 + lam/2 (J - 1)^2``
    with ``R = U V^T`` from the rotation-variant SVD and ``J = det F``. Gradient
    ``P = 2 mu (F - R) + lam (J - 1) J F^-T``, exact for inverted elements.

    Hessian eigensystem (Smith, De Goes, Kim 2019), with ``p_i = J / sigma_i`` the product
    of the other two singular values: scaling block ``A_ii = 2 mu + lam p_i^2``,
    ``A_ij = lam p_i p_j + lam (J - 1) sigma_k``; twist
    ``2 mu (1 - 2 / (sigma_i + sigma_j)) + lam (J - 1) sigma_k``; flip
    ``2 mu - lam (J - 1) sigma_k``. Like ARAP it is unbounded where sigma_i + sigma_j = 0
    (a collapsed element); the exact Hessian takes its value at ``|sigma_i + sigma_j| =
    PAIR_SUM_FLOOR`` there, and the projected Hessian is finite everywhere.

    Parameters
    ----------
    mu : float or (t,) float
        Shear modulus in Pa, >= 0.
    lam : float or (t,) float
        First Lame parameter in Pa (matches linear elasticity at rest as is).
    """

    mu: float | np.ndarray
    lam: float | np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "mu", as_parameter(self.mu, "mu", nonnegative=True))
        object.__setattr__(self, "lam", as_parameter(self.lam, "lam", nonnegative=False))

    def energy(self, F):
        """Energy density psi : (t,) in Pa for F : (t, 3, 3)."""
        F = check_F(F)
        t = F.shape[0]
        mu, lam = per_element(self.mu, t, "mu"), per_element(self.lam, t, "lam")
        _, S, _ = svd_rv(F)
        Jm1 = det3(F) - 1.0
        return mu * ((S - 1.0) ** 2).sum(axis=1) + 0.5 * lam * Jm1 * Jm1

    def gradient(self, F):
        """First Piola-Kirchhoff stress : (t, 3, 3) in Pa."""
        F = check_F(F)
        t = F.shape[0]
        mu, lam = per_element(self.mu, t, "mu"), per_element(self.lam, t, "lam")
        U, _, Vt = svd_rv(F)
        Jm1 = det3(F) - 1.0
        return 2.0 * mu[:, None, None] * (F - U @ Vt) + (lam * Jm1)[:, None, None] * cofactor(F)

    def hessian(self, F, project=True):
        """Hessian : (t, 9, 9) in Pa, row-major vec(F), from the analytic eigensystem."""
        F = check_F(F)
        t = F.shape[0]
        mu, lam = per_element(self.mu, t, "mu"), per_element(self.lam, t, "lam")
        U, S, Vt = svd_rv(F)
        s0, s1, s2 = S[:, 0], S[:, 1], S[:, 2]
        p = np.stack([s1 * s2, s2 * s0, s0 * s1], axis=1)  # p_k = J / sigma_k
        lJ = lam * (s0 * s1 * s2 - 1.0)
        A = lam[:, None, None] * p[:, :, None] * p[:, None, :]
        A[:, 1, 2] += lJ * s0
        A[:, 2, 1] += lJ * s0
        A[:, 0, 2] += lJ * s1
        A[:, 2, 0] += lJ * s1
        A[:, 0, 1] += lJ * s2
        A[:, 1, 0] += lJ * s2
        A[:, [0, 1, 2], [0, 1, 2]] += 2.0 * mu[:, None]
        pair_sum = np.stack([s1 + s2, s2 + s0, s0 + s1], axis=1)
        volume = lJ[:, None] * S  # lam (J - 1) sigma_k for pair k
        mu2 = 2.0 * mu[:, None]
        if project:
            # the ARAP part 2 mu (1 - 2/s) -> -inf as s -> 0+: keep it finite, the clamp
            # then gives 0 (it is only negative-infinite where the Hessian is unbounded)
            pair_sum = np.maximum(pair_sum, _TINY_PAIR)
        else:
            pair_sum = floored_pair_sum(pair_sum, PAIR_SUM_FLOOR)
        twist = mu2 * (1.0 - 2.0 / pair_sum) + volume
        flip = mu2 - volume
        return eigensystem_hessian(U, Vt, A, twist, flip, project)

