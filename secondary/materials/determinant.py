"""Determinant of batched 3x3 deformation gradients and its first and second derivatives.

``J = det F`` with ``F : (t, 3, 3)``; derivatives in row-major ``vec(F)`` (see
:mod:`secondary.materials.base`). All are polynomial in F, so they are defined for singular
and inverted elements too (the stable neo-Hookean and corotated energies need that).
"""

from __future__ import annotations

import numpy as np

__all__ = ["det3", "cofactor", "hessian_of_det"]


def det3(F: np.ndarray) -> np.ndarray:
    """det F : (t,) of F : (t, 3, 3)."""
    a, b, c = F[:, 0, 0], F[:, 0, 1], F[:, 0, 2]
    d, e, f = F[:, 1, 0], F[:, 1, 1], F[:, 1, 2]
    g, h, i = F[:, 2, 0], F[:, 2, 1], F[:, 2, 2]
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def cofactor(F: np.ndarray) -> np.ndarray:
    """dJ/dF = J F^-T : (t, 3, 3), defined for singular F too."""
    a, b, c = F[:, 0, 0], F[:, 0, 1], F[:, 0, 2]
    d, e, f = F[:, 1, 0], F[:, 1, 1], F[:, 1, 2]
    g, h, i = F[:, 2, 0], F[:, 2, 1], F[:, 2, 2]
    C = np.empty_like(F)
    C[:, 0, 0] = e * i - f * h
    C[:, 0, 1] = f * g - d * i
    C[:, 0, 2] = d * h - e * g
    C[:, 1, 0] = c * h - b * i
    C[:, 1, 1] = a * i - c * g
    C[:, 1, 2] = b * g - a * h
    C[:, 2, 0] = b * f - c * e
    C[:, 2, 1] = c * d - a * f
    C[:, 2, 2] = a * e - b * d
    return C


def _det_hessian_pattern():
    """Sparsity of d2J/dvec(F)^2: entry ``rows[n]`` (of 81) is ``signs[n] * vec(F)[cols[n]]``.

    d2J / dF_ij dF_kl = eps_ikm eps_jln F_mn: 36 non-zeros, each +-one entry of F.
    """
    eps = np.zeros((3, 3, 3))
    eps[0, 1, 2] = eps[1, 2, 0] = eps[2, 0, 1] = 1.0
    eps[0, 2, 1] = eps[2, 1, 0] = eps[1, 0, 2] = -1.0
    C = np.einsum("ikm,jln->ijklmn", eps, eps).reshape(81, 9)
    rows, cols = np.nonzero(C)
    return rows, cols, C[rows, cols]


_HJ_ROWS, _HJ_COLS, _HJ_SIGNS = _det_hessian_pattern()


def hessian_of_det(F: np.ndarray) -> np.ndarray:
    """d2J/dvec(F)^2 : (t, 9, 9), row-major vec; linear in F.

    A gather, not a matrix product: a 2-D BLAS call here would start OpenBLAS threads.
    """
    H = np.zeros((F.shape[0], 81))
    H[:, _HJ_ROWS] = F.reshape(-1, 9)[:, _HJ_COLS] * _HJ_SIGNS
    return H.reshape(-1, 9, 9)


