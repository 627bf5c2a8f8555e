"""Linear (small-strain) elasticity: psi = mu eps:eps + lam/2 tr(eps)^2, eps = sym(F) - I."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Material
from .parameters import as_parameter, check_F, chunked, per_element

__all__ = ["Linear"]


def _constant_projectors():
    """(9, 9) projectors in row-major vec(F): symmetric deviatoric part and trace part."""
    eye9 = np.eye(9)
    transpose = np.eye(9).reshape(3, 3, 3, 3).transpose(0, 1, 3, 2).reshape(9, 9)
    sym = 0.5 * (eye9 + transpose)
    vec_i = np.eye(3).reshape(9)
    trace = np.outer(vec_i, vec_i) / 3.0
    return sym - trace, trace


_DEVIATORIC, _TRACE = _constant_projectors()


@dataclass(frozen=True, eq=False)
class Linear(Material):
    """Linear elasticity on the infinitesimal strain eps = (F + F^T)/2 - I.

    psi = mu eps:eps + lam/2 tr(eps)^2. Not rotation invariant: use it for small
    deformations or as a reference. Its Hessian is constant,
    ``2 mu P_dev + (2 mu + 3 lam) P_tr`` (P_dev, P_tr the projectors on the symmetric
    trace-free and the trace directions; the skew directions have eigenvalue 0), so the
    PSD projection is closed form and exact.

    Parameters
    ----------
    mu : float or (t,) float
        Shear modulus in Pa, >= 0.
    lam : float or (t,) float
        First Lame parameter in Pa (may be negative for auxetic materials).
    """

    mu: float | np.ndarray
    lam: float | np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "mu", as_parameter(self.mu, "mu", nonnegative=True))
        object.__setattr__(self, "lam", as_parameter(self.lam, "lam", nonnegative=False))

    def _strain(self, F):
        return 0.5 * (F + np.swapaxes(F, 1, 2)) - np.eye(3)

    def energy(self, F):
        """Energy density psi : (t,) in Pa for F : (t, 3, 3)."""
        F = check_F(F)
        t = F.shape[0]
        mu, lam = per_element(self.mu, t, "mu"), per_element(self.lam, t, "lam")
        eps = self._strain(F)
        tr = np.trace(eps, axis1=1, axis2=2)
        return mu * np.einsum("tij,tij->t", eps, eps) + 0.5 * lam * tr * tr

    def gradient(self, F):
        """First Piola-Kirchhoff stress 2 mu eps + lam tr(eps) I : (t, 3, 3) in Pa."""
        F = check_F(F)
        t = F.shape[0]
        mu, lam = per_element(self.mu, t, "mu"), per_element(self.lam, t, "lam")
        eps = self._strain(F)
        tr = np.trace(eps, axis1=1, axis2=2)
        return 2.0 * mu[:, None, None] * eps + (lam * tr)[:, None, None] * np.eye(3)

    def hessian(self, F, project=True):
        """Constant Hessian : (t, 9, 9) in Pa, row-major vec(F); PSD-clamped if project."""
        F = check_F(F)
        t = F.shape[0]
        mu, lam = per_element(self.mu, t, "mu"), per_element(self.lam, t, "lam")
        dev = 2.0 * mu
        vol = 2.0 * mu + 3.0 * lam
        if project:
            dev = np.maximum(dev, 0.0)
            vol = np.maximum(vol, 0.0)
        return chunked(_combine, np.empty((t, 9, 9)), dev, vol)


def _combine(dev, vol):
    H = dev[:, None, None] * _DEVIATORIC
    H += vol[:, None, None] * _TRACE
    return H
