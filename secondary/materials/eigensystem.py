"""Hessians of isotropic energies from their analytic eigensystem (Smith, De Goes, Kim 2019).

The materials give the twist and flip eigenvalues as closed forms in which the ratios
``(psi_i -+ psi_j) / (sigma_i -+ sigma_j)`` have been divided out, so repeated singular
values are exact, not a special case. The one remaining singularity, ``sigma_i + sigma_j
-> 0`` in the ARAP-like twist term, is where the exact Hessian is unbounded (the rotation
is not differentiable); its eigenvalue goes to -infinity and the projection clamps it to 0.
"""

from __future__ import annotations

import numpy as np

from .parameters import chunked
from .psd import project_psd3

__all__ = ["eigensystem_hessian", "floored_pair_sum", "PAIRS"]

#: The three twist/flip pairs (i, j), indexed by the complementary singular value k:
#: pair k couples sigma_i and sigma_j with (i, j) = ((k + 1) % 3, (k + 2) % 3).
PAIRS = ((1, 2), (2, 0), (0, 1))
SQRT_HALF = float(np.sqrt(0.5))


def floored_pair_sum(pair_sum: np.ndarray, floor: float) -> np.ndarray:
    """``sigma_i + sigma_j`` (t, 3) kept at least ``floor`` away from 0, sign kept (an
    exact 0 becomes ``+floor``): the ARAP-like twist eigenvalue ``1 - 2 / (sigma_i +
    sigma_j)`` is then finite, its value at that distance, where the exact one is
    unbounded (a collapsed element: a joint scaled to zero)."""
    small = np.abs(pair_sum) < floor
    if not np.any(small):
        return pair_sum
    return np.where(small, np.where(pair_sum < 0, -floor, floor), pair_sum)


def eigensystem_hessian(U, Vt, A, twist, flip, project):
    """Hessian of an isotropic energy from its analytic eigensystem.

    With ``F = U diag(sigma) V^T`` and ``psi_i = dpsi/dsigma_i`` the Hessian is
    (Smith, De Goes, Kim 2019) the 3x3 scaling block ``A = d2psi/dsigma^2`` acting on
    ``U diag(.) V^T`` plus, for each pair (i, j), a twist mode ``U (e_i e_j^T - e_j e_i^T)
    V^T / sqrt 2`` with eigenvalue ``(psi_i + psi_j) / (sigma_i + sigma_j)`` and a flip mode
    ``U (e_i e_j^T + e_j e_i^T) V^T / sqrt 2`` with eigenvalue ``(psi_i - psi_j) / (sigma_i -
    sigma_j)``. Materials pass those eigenvalues in closed form, so repeated singular
    values need no special case.

    Parameters
    ----------
    U, Vt : (t, 3, 3) float
        Rotation-variant SVD factors of F.
    A : (t, 3, 3) float
        Symmetric scaling block.
    twist, flip : (t, 3) float
        Eigenvalues of pair k, which couples sigma_i, sigma_j with
        (i, j) = ((k + 1) % 3, (k + 2) % 3).
    project : bool
        Clamp negative eigenvalues to zero (PSD projection).

    Returns
    -------
    (t, 9, 9) float
        Symmetric Hessian in row-major vec(F) coordinates.
    """
    if project:
        A = project_psd3(A)
        twist = np.maximum(twist, 0.0)
        flip = np.maximum(flip, 0.0)
    out = np.empty((U.shape[0], 9, 9))
    return chunked(_assemble_eigensystem, out, U, Vt, A, twist, flip)


def _assemble_eigensystem(U, Vt, A, twist, flip):
    """H = M^T C M for one block of elements; see _eigensystem_hessian."""
    t = U.shape[0]
    # Work component-major (elements last, contiguous) until the single batched matmul.
    Uc = np.ascontiguousarray(U.transpose(2, 1, 0))  # Uc[a, i] = U[:, i, a]
    Vc = np.ascontiguousarray(Vt.transpose(1, 2, 0))  # Vc[b, j] = V[:, j, b]
    # P[a, b, 3 i + j] = vec(u_a v_b^T)[3 i + j] = U[i, a] V[j, b]
    P = (Uc[:, None, :, None, :] * Vc[None, :, None, :, :]).reshape(3, 3, 9, t)
    # Modes (rows): scaling u_a v_a^T, then twist and flip of each pair k.
    M = np.empty((9, 9, t))
    for a in range(3):
        M[a] = P[a, a]
    for k, (i, j) in enumerate(PAIRS):
        M[3 + k] = (P[i, j] - P[j, i]) * SQRT_HALF
        M[6 + k] = (P[i, j] + P[j, i]) * SQRT_HALF
    # N = C M with the core C = blockdiag(A, diag(twist), diag(flip)) acting on the modes
    Ac = np.ascontiguousarray(A.transpose(1, 2, 0))
    N = np.empty((9, 9, t))
    for a in range(3):
        N[a] = Ac[a, 0] * M[0] + Ac[a, 1] * M[1] + Ac[a, 2] * M[2]
    N[3:6] = twist.T[:, None, :] * M[3:6]
    N[6:9] = flip.T[:, None, :] * M[6:9]
    # H = M^T C M, elements first
    H = np.ascontiguousarray(N.transpose(2, 1, 0)) @ np.ascontiguousarray(M.transpose(2, 0, 1))
    H += np.swapaxes(H, 1, 2).copy()
    H *= 0.5
    return H
