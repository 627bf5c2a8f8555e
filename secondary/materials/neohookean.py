"""Stable neo-Hookean (Smith, De Goes, Kim 2018; Kim and Eberle, "Dynamic Deformables").

psi = mu/2 (I_C - 3) - mu (J - 1) + lam/2 (J - 1)^2, I_C = |F|_F^2, J = det F.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Material
from .determinant import cofactor, det3, hessian_of_det
from .eigensystem import eigensystem_hessian
from .parameters import as_parameter, check_F, chunked, per_element
from .svd import svd_rv

__all__ = ["StableNeoHookean"]


@dataclass(frozen=True, eq=False)
class StableNeoHookean(Material):
    """Rest-stable neo-Hookean energy, defined for inverted (det F < 0) elements.

    ``psi = mu/2 (|F|^2 - 3) - mu (J - 1) + lam/2 (J - 1)^2`` (the form of Kim and Eberle's
    "Dynamic Deformables" course notes, equal to ``mu/2 (I_C - 3) + lam/2 (J - alpha)^2``
    with ``alpha = 1 + mu / lam`` up to a constant). Zero energy and stress at any
    rotation; gradient ``P = mu F + (lam (J - 1) - mu) J F^-T``.

    ``lam`` here is the parameter of this energy, not the Lame parameter: its small-strain
    limit is linear elasticity with Lame parameters (mu, lam - mu). Use :meth:`from_lame`
    to build it from Lame parameters (``lam = lam_lame + mu``).

    Hessian: the exact one is closed form without an SVD,
    ``mu I + lam vec(cof F) vec(cof F)^T + (lam (J - 1) - mu) d2J/dF2``. The projected one
    uses the analytic eigensystem (Smith, De Goes, Kim 2019) with ``p_i = J / sigma_i``
    and ``c = lam (J - 1) - mu``: scaling block ``A_ii = mu + lam p_i^2``,
    ``A_ij = lam p_i p_j + c sigma_k``; twist ``mu + c sigma_k``; flip ``mu - c sigma_k``.
    All are polynomials in the singular values, so it is exact for repeated and
    inverted singular values alike.

    Parameters
    ----------
    mu : float or (t,) float
        Shear modulus in Pa, >= 0.
    lam : float or (t,) float
        Volume stiffness of this energy in Pa (``lam_lame + mu``, see above).
    """

    mu: float | np.ndarray
    lam: float | np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "mu", as_parameter(self.mu, "mu", nonnegative=True))
        object.__setattr__(self, "lam", as_parameter(self.lam, "lam", nonnegative=False))

    @classmethod
    def from_lame(cls, mu, lam) -> "StableNeoHookean":
        """The energy whose small-strain limit is linear elasticity with Lame (mu, lam).

        Parameters
        ----------
        mu, lam : float or (t,) float
            Lame parameters in Pa, e.g. from :func:`lame`.
        """
        return cls(mu=mu, lam=np.add(lam, mu))

    def energy(self, F):
        """Energy density psi : (t,) in Pa for F : (t, 3, 3)."""
        F = check_F(F)
        t = F.shape[0]
        mu, lam = per_element(self.mu, t, "mu"), per_element(self.lam, t, "lam")
        Jm1 = det3(F) - 1.0
        Ic = np.einsum("tij,tij->t", F, F)
        return 0.5 * mu * (Ic - 3.0) - mu * Jm1 + 0.5 * lam * Jm1 * Jm1

    def gradient(self, F):
        """First Piola-Kirchhoff stress : (t, 3, 3) in Pa."""
        F = check_F(F)
        t = F.shape[0]
        mu, lam = per_element(self.mu, t, "mu"), per_element(self.lam, t, "lam")
        c = lam * (det3(F) - 1.0) - mu
        return mu[:, None, None] * F + c[:, None, None] * cofactor(F)

    def hessian(self, F, project=True):
        """Hessian : (t, 9, 9) in Pa, row-major vec(F); PSD projection if project."""
        F = check_F(F)
        t = F.shape[0]
        mu, lam = per_element(self.mu, t, "mu"), per_element(self.lam, t, "lam")
        if not project:
            return chunked(_exact_hessian, np.empty((t, 9, 9)), F, mu, lam)
        U, S, Vt = svd_rv(F)
        s0, s1, s2 = S[:, 0], S[:, 1], S[:, 2]
        p = np.stack([s1 * s2, s2 * s0, s0 * s1], axis=1)  # p_k = J / sigma_k
        c = lam * (s0 * s1 * s2 - 1.0) - mu
        A = lam[:, None, None] * p[:, :, None] * p[:, None, :]
        A[:, 1, 2] += c * s0
        A[:, 2, 1] += c * s0
        A[:, 0, 2] += c * s1
        A[:, 2, 0] += c * s1
        A[:, 0, 1] += c * s2
        A[:, 1, 0] += c * s2
        A[:, [0, 1, 2], [0, 1, 2]] += mu[:, None]
        cs = c[:, None] * S  # c sigma_k for pair k
        twist = mu[:, None] + cs
        flip = mu[:, None] - cs
        return eigensystem_hessian(U, Vt, A, twist, flip, project)


def _exact_hessian(F, mu, lam):
    """mu I + lam vec(cof) vec(cof)^T + (lam (J - 1) - mu) d2J/dF2 : (b, 9, 9)."""
    c = lam * (det3(F) - 1.0) - mu
    g = cofactor(F).reshape(-1, 9)
    H = hessian_of_det(F * c[:, None, None])  # d2J/dF2 is linear in F
    H += (lam[:, None] * g)[:, :, None] * g[:, None, :]
    H[:, _DIAG9, _DIAG9] += mu[:, None]
    return H


_DIAG9 = np.arange(9)
