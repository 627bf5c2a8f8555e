"""Vectorised Jacobi rotations on batches of 3x3 matrices (the kernel of the SVD and of the
PSD projection of 3x3 blocks).

Arrays are component-major, ``(3, 3, t)`` or ``(3, t)``, so that every operation is a
contiguous vector operation over the ``t`` elements; nothing loops over elements.
"""

from __future__ import annotations

import numpy as np

__all__ = ["dot3", "jacobi_rotation", "rotate", "jacobi_sweeps", "JACOBI_PAIRS"]

#: added to a root so that a zero rotation angle gives no 0/0
TINY = 1e-300
#: the three coordinate planes a cyclic sweep rotates in, in order
JACOBI_PAIRS = ((0, 1), (0, 2), (1, 2))


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def jacobi_rotation(alpha, beta, gamma):
    """Cosine and sine of the plane rotation that makes two columns orthogonal.

    alpha, beta are the squared norms of the columns p, q and gamma their inner product;
    the rotation p' = c p - s q, q' = s p + c q is the smaller of the two that zero gamma.
    """
    d = beta - alpha
    g2 = 2.0 * gamma
    r = np.sqrt(d * d + g2 * g2) + TINY
    tan = g2 / (d + np.copysign(r, d))
    c = 1.0 / np.sqrt(1.0 + tan * tan)
    return tan, c, c * tan


def rotate(X: np.ndarray, p: int, q: int, c: np.ndarray, s: np.ndarray) -> None:
    xp = X[p]
    xq = X[q]
    xp_new = c * xp - s * xq
    X[q] = s * xp + c * xq
    X[p] = xp_new


def jacobi_sweeps(G: dict, W: np.ndarray, sweeps: int) -> None:
    """Cyclic two-sided Jacobi sweeps on batched symmetric 3x3 matrices, in place.

    G maps (i, j), i <= j, to the (t,) entries of the matrices; W : (3, 3, t) accumulates
    the rotations (W[p] is the p-th eigenvector estimate). G tends to W^T G0 W, diagonal.
    """
    zero = np.zeros(W.shape[2])
    for _ in range(sweeps):
        for p, q in JACOBI_PAIRS:
            r = 3 - p - q
            tan, c, s = jacobi_rotation(G[p, p], G[q, q], G[p, q])
            tg = tan * G[p, q]
            G[p, p] = G[p, p] - tg
            G[q, q] = G[q, q] + tg
            G[p, q] = zero
            krp, krq = (min(r, p), max(r, p)), (min(r, q), max(r, q))
            grp, grq = G[krp], G[krq]
            G[krp] = c * grp - s * grq
            G[krq] = s * grp + c * grq
            rotate(W, p, q, c, s)
