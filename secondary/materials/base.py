"""The material interface (``Material``) and the Lame parameters.

Every material works on a batch of deformation gradients ``F : (t, 3, 3) float`` (one per
element) and returns per-element values; nothing here loops over elements in Python.

Conventions used by every material in this package:

* ``vec(F)`` is ROW-MAJOR: ``vec(F)[3 * i + j] = F[i, j]``, i.e. ``F.reshape(t, 9)``. A
  Hessian ``H : (t, 9, 9)`` is ``d2 psi / dvec(F)^2`` in that ordering.
* Energies are densities per unit rest volume. With stiffness parameters in Pa the energy
  density is in Pa = J/m^3, the first Piola-Kirchhoff stress in Pa and the Hessian in Pa
  (per unit strain squared).
* The singular value decomposition is rotation-variant (``svd_rv``): ``U`` and ``V`` are
  rotations and an inversion shows up as a negative smallest singular value.

Projected Hessians come from the analytic eigensystem of each energy
(:mod:`.eigensystem`), with the rotation-variant SVD of :mod:`.svd` and the 3x3 block
projection of :mod:`.psd`.
"""


from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

__all__ = ["lame", "Material"]


def lame(youngs_modulus, poisson_ratio):
    """Lame parameters from Young's modulus and Poisson's ratio.

    Parameters
    ----------
    youngs_modulus : float or (t,) float
        Young's modulus E in Pa; must be > 0.
    poisson_ratio : float or (t,) float
        Poisson's ratio nu, dimensionless; must satisfy -1 < nu < 0.5.

    Returns
    -------
    mu : float or (t,) float
        Shear modulus E / (2 (1 + nu)) in Pa.
    lam : float or (t,) float
        First Lame parameter E nu / ((1 + nu) (1 - 2 nu)) in Pa (negative for nu < 0).

    Raises
    ------
    ValueError
        If E is not positive and finite or nu is outside (-1, 0.5).
    """
    E = np.asarray(youngs_modulus, dtype=float)
    nu = np.asarray(poisson_ratio, dtype=float)
    if not np.all(np.isfinite(E)) or not np.all(E > 0):
        raise ValueError(
            f"youngs_modulus must be positive and finite (in Pa), got {youngs_modulus!r}"
        )
    if not np.all(np.isfinite(nu)) or not np.all((nu > -1.0) & (nu < 0.5)):
        raise ValueError(
            f"poisson_ratio must satisfy -1 < nu < 0.5 (0.5 is incompressible and has no "
            f"finite lambda), got {poisson_ratio!r}"
        )
    mu = E / (2.0 * (1.0 + nu))
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    if mu.ndim == 0:
        return float(mu), float(lam)
    return mu, lam


class Material(ABC):
    """A hyperelastic energy density evaluated on all elements at once.

    Subclasses are frozen dataclasses whose stiffness parameters are floats or ``(t,)``
    arrays (one value per element), broadcast against the elements of ``F``.
    """

    #: the mesh kind it goes with (see :func:`secondary.body.make_body`)
    element_kind = "tet"

    @abstractmethod
    def energy(self, F: np.ndarray) -> np.ndarray:
        """Energy density per unit rest volume.

        Parameters
        ----------
        F : (t, 3, 3) float
            Deformation gradients.

        Returns
        -------
        (t,) float
            psi(F) in Pa (J/m^3) when the stiffness parameters are in Pa.
        """

    @abstractmethod
    def gradient(self, F: np.ndarray) -> np.ndarray:
        """First Piola-Kirchhoff stress dpsi/dF.

        Parameters
        ----------
        F : (t, 3, 3) float
            Deformation gradients.

        Returns
        -------
        (t, 3, 3) float
            P[e, i, j] = dpsi_e / dF[e, i, j], in Pa.
        """

    @abstractmethod
    def hessian(self, F: np.ndarray, project: bool = True) -> np.ndarray:
        """Second derivative d2psi/dvec(F)^2 with row-major vec (``F.reshape(t, 9)``).

        Parameters
        ----------
        F : (t, 3, 3) float
            Deformation gradients.
        project : bool
            If True return the per-element positive semi-definite projection (negative
            eigenvalues clamped to zero) instead of the exact Hessian.

        Returns
        -------
        (t, 9, 9) float
            Symmetric per-element Hessians in Pa.
        """

