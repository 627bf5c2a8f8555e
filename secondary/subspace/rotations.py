"""Batched closest rotations of 3 x 3 matrices, warm-started (for the local step).

The rotation maximising ``tr(R^T S)`` over SO(3) (the polar rotation ``U V^T`` of the
rotation-variant SVD, inverted matrices included) is the quaternion of the largest
eigenvalue of Horn's symmetric 4 x 4 matrix ``N(S)``. A local-global solve needs it for
every cluster at every iteration, for matrices that change little from one iteration to
the next; a Rayleigh-Ritz step on the largest eigenvector, started from the previous
quaternions, costs a few batched 4-vector products where a batched LAPACK SVD costs
about 4 us per matrix. Iterated, it converges to the exact rotation (the fixed point
of a local-global solve is unchanged). :func:`closest_rotations` is the exact SVD.
"""

from __future__ import annotations

import numpy as np

from secondary.materials.svd import svd_rv

__all__ = ["horn_matrices", "quaternion_rotations", "ritz_rotations", "closest_rotations"]


def _horn_map() -> np.ndarray:
    """(9, 16) linear map from row-major ``S`` to Horn's ``N``."""
    H = np.zeros((3, 3, 4, 4))
    x, y, z = 0, 1, 2
    for (i, j), entries in {
        (x, x): [(0, 0, 1), (1, 1, 1), (2, 2, -1), (3, 3, -1)],
        (y, y): [(0, 0, 1), (1, 1, -1), (2, 2, 1), (3, 3, -1)],
        (z, z): [(0, 0, 1), (1, 1, -1), (2, 2, -1), (3, 3, 1)],
        (z, y): [(0, 1, 1), (2, 3, 1)], (y, z): [(0, 1, -1), (2, 3, 1)],
        (x, z): [(0, 2, 1), (1, 3, 1)], (z, x): [(0, 2, -1), (1, 3, 1)],
        (y, x): [(0, 3, 1), (1, 2, 1)], (x, y): [(0, 3, -1), (1, 2, 1)],
    }.items():
        for a, b, v in entries:
            H[i, j, a, b] += v
            if a != b:
                H[i, j, b, a] += v
    return H.reshape(9, 16)


def _rotation_map() -> np.ndarray:
    """(16, 9) linear map from ``vec(q q^T)`` to the row-major rotation of unit ``q``."""
    R = np.zeros((4, 4, 3, 3))
    w, x, y, z = range(4)

    def put(i, j, terms):
        for a, b, v in terms:
            R[a, b, i, j] += v

    # homogeneous quadratics in q (equal to the usual formula for |q| = 1)
    put(0, 0, [(w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)])
    put(1, 1, [(w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)])
    put(2, 2, [(w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)])
    put(0, 1, [(x, y, 2), (w, z, -2)])
    put(0, 2, [(x, z, 2), (w, y, 2)])
    put(1, 0, [(x, y, 2), (w, z, 2)])
    put(1, 2, [(y, z, 2), (w, x, -2)])
    put(2, 0, [(x, z, 2), (w, y, -2)])
    put(2, 1, [(y, z, 2), (w, x, 2)])
    return R.reshape(16, 9)


_HORN = _horn_map()
_ROT = _rotation_map()


def horn_matrices(S: np.ndarray) -> np.ndarray:
    """(K, 4, 4) Horn's matrices of ``S`` (K, 3, 3): ``q^T N q = tr(R(q)^T S)``."""
    return (S.reshape(-1, 9) @ _HORN).reshape(-1, 4, 4)


def quaternion_rotations(q: np.ndarray) -> np.ndarray:
    """(K, 3, 3) rotation matrices of unit quaternions ``q`` (K, 4) = (w, x, y, z)."""
    qq = (q[:, :, None] * q[:, None, :]).reshape(-1, 16)
    return (qq @ _ROT).reshape(-1, 3, 3)


def ritz_rotations(S: np.ndarray, q: np.ndarray, steps: int = 1):
    """Closest rotations of ``S`` (K, 3, 3) by ``steps`` Rayleigh-Ritz steps from ``q``.

    Each step maximises ``q^T N q`` on the plane of ``q`` and its residual
    ``N q - (q^T N q) q`` (a closed-form 2 x 2 eigenproblem): exact in one step when the
    other three eigenvalues of ``N`` are equal, which they nearly are for any ``S`` close
    to a rotation times a uniform scale.

    Returns (R (K, 3, 3), q (K, 4) the updated unit quaternions, to start the next call).
    """
    N = horn_matrices(S)
    q = np.array(q, dtype=float)
    for _ in range(steps):
        w = np.einsum("kij,kj->ki", N, q)  # (einsum: a batched 4-vector product without
        rho = np.einsum("ki,ki->k", q, w)  # the overhead of stacked matmul)
        r = w - rho[:, None] * q
        beta = np.sqrt(np.einsum("ki,ki->k", r, r))
        ok = beta > 1e-15 * (np.abs(rho) + np.sqrt(np.einsum("ki,ki->k", w, w)) + 1e-300)
        p = r / np.where(ok, beta, 1.0)[:, None]
        gamma = np.einsum("ki,kij,kj->k", p, N, p)
        theta = np.where(ok, 0.5 * np.arctan2(2.0 * beta, rho - gamma), 0.0)
        q = np.cos(theta)[:, None] * q + np.sin(theta)[:, None] * p
        q /= np.sqrt(np.einsum("ki,ki->k", q, q))[:, None]
    return quaternion_rotations(q), q


def closest_rotations(S: np.ndarray) -> np.ndarray:
    """(K, 3, 3) exact closest rotations ``U V^T`` of the rotation-variant SVD
    (:func:`secondary.materials.svd.svd_rv`, ``det R = +1``), as the materials take them."""
    U, _, Vt = svd_rv(S)
    return U @ Vt
