"""Linear blend skinning with affine handles, and its (constant) Jacobian.

Conventions (shared by the whole project):

- A dof vector of ``n`` vertices has length ``3n``, vertex-major interleaved:
  ``x.reshape(n, 3)`` gives the positions.
- Handle ``i`` has the 3x4 affine matrix ``A_i = [L_i | t_i]``; its 12 parameters are
  stored row-major, ``p[12*i + 4*r + c] = A_i[r, c]``.
- LBS: ``x_j = sum_i W[j, i] * A_i @ [X_j; 1]``. Then ``x = J @ p`` with the constant
  matrix ``J = dx/dp`` of shape ``(3n, 12m)`` (libigl calls it the LBS matrix), and the
  rig displacement is ``u_r = J @ p - X.ravel()``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = [
    "lbs_jacobian",
    "affine_params",
    "affine_matrices",
    "identity_transforms",
    "lbs_deform",
    "LBSRig",
]


def _as_points(X, name: str = "X") -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} has {np.count_nonzero(~np.isfinite(X))} non-finite values")
    return X


def _as_weights(W, n: int) -> np.ndarray:
    W = np.asarray(W, dtype=float)
    if W.ndim != 2:
        raise ValueError(f"W must have shape (n, m), got {W.shape}")
    if W.shape[0] != n:
        raise ValueError(f"W has {W.shape[0]} rows but X has {n} vertices")
    if W.shape[1] == 0:
        raise ValueError("W has no columns (no handles)")
    if not np.all(np.isfinite(W)):
        raise ValueError(f"W has {np.count_nonzero(~np.isfinite(W))} non-finite values")
    return W


def _as_affine(A, m: int | None = None) -> np.ndarray:
    A = np.asarray(A, dtype=float)
    if A.ndim != 3 or A.shape[1:] != (3, 4):
        raise ValueError(f"A must have shape (m, 3, 4), got {A.shape}")
    if m is not None and A.shape[0] != m:
        raise ValueError(f"A has {A.shape[0]} transforms but W has {m} handles")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"A has {np.count_nonzero(~np.isfinite(A))} non-finite values")
    return A


def lbs_jacobian(X, W) -> sp.csr_matrix:
    """The LBS matrix ``J = dx/dp``.

    Parameters
    ----------
    X : (n, 3) float
        Rest positions.
    W : (n, m) float
        Skinning weights, one column per handle.

    Returns
    -------
    J : (3n, 12m) scipy.sparse.csr_matrix
        ``J[3j + r, 12i + 4r + c] = W[j, i] * [X_j, 1][c]``; exact zeros of ``W`` are
        not stored.
    """
    X = _as_points(X)
    n = X.shape[0]
    W = _as_weights(W, n)
    m = W.shape[1]
    Xh = np.hstack([X, np.ones((n, 1))])  # (n, 4)
    j, i = np.nonzero(W)  # (k,), (k,)
    w = W[j, i]
    r = np.arange(3)
    c = np.arange(4)
    # broadcast to (k, 3, 4)
    rows = 3 * j[:, None, None] + r[None, :, None] + 0 * c[None, None, :]
    cols = 12 * i[:, None, None] + 4 * r[None, :, None] + c[None, None, :]
    vals = w[:, None, None] * Xh[j][:, None, :] * np.ones((1, 3, 1))
    J = sp.coo_matrix(
        (vals.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * n, 12 * m)
    ).tocsr()
    J.sum_duplicates()
    return J


def affine_params(A) -> np.ndarray:
    """Flatten affine matrices to a parameter vector.

    Parameters
    ----------
    A : (m, 3, 4) float
        ``A_i = [L_i | t_i]``.

    Returns
    -------
    p : (12m,) float
        ``p[12*i + 4*r + c] = A[i, r, c]``.
    """
    A = _as_affine(A)
    return A.reshape(-1).copy()


def affine_matrices(p) -> np.ndarray:
    """Inverse of :func:`affine_params`: ``p (12m,) -> A (m, 3, 4)``."""
    p = np.asarray(p, dtype=float)
    if p.ndim != 1 or p.size % 12 != 0:
        raise ValueError(f"p must be a vector whose length is a multiple of 12, got shape {p.shape}")
    return p.reshape(-1, 3, 4).copy()


def identity_transforms(m: int) -> np.ndarray:
    """``m`` identity affine matrices, shape (m, 3, 4)."""
    A = np.zeros((m, 3, 4))
    A[:, :, :3] = np.eye(3)
    return A


def lbs_deform(X, W, A) -> np.ndarray:
    """Linear blend skinning of the rest positions.

    Parameters
    ----------
    X : (n, 3) float
    W : (n, m) float
    A : (m, 3, 4) float

    Returns
    -------
    x : (n, 3) float
        ``x_j = sum_i W[j, i] * A_i @ [X_j; 1]``.
    """
    X = _as_points(X)
    W = _as_weights(W, X.shape[0])
    A = _as_affine(A, W.shape[1])
    Xh = np.hstack([X, np.ones((X.shape[0], 1))])
    # blend the matrices per vertex, then apply: (n, 3, 4) @ (n, 4)
    return np.einsum("ji,irc,jc->jr", W, A, Xh, optimize=True)


@dataclass(frozen=True, eq=False)
class LBSRig:
    """A linear-blend-skinning rig with affine handles.

    Parameters
    ----------
    X : (n, 3) float
        Rest positions.
    W : (n, m) float
        Skinning weights.

    Attributes
    ----------
    J : (3n, 12m) scipy.sparse.csr_matrix
        The constant LBS Jacobian (computed on construction).
    """

    X: np.ndarray
    W: np.ndarray
    J: sp.csr_matrix = field(init=False, repr=False)

    def __post_init__(self):
        X = _as_points(self.X)
        W = _as_weights(self.W, X.shape[0])
        X.setflags(write=False)
        W.setflags(write=False)
        object.__setattr__(self, "X", X)
        object.__setattr__(self, "W", W)
        object.__setattr__(self, "J", lbs_jacobian(X, W))

    @property
    def n_vertices(self) -> int:
        return self.X.shape[0]

    @property
    def n_handles(self) -> int:
        return self.W.shape[1]

    @property
    def n_params(self) -> int:
        return 12 * self.n_handles

    def rest_params(self) -> np.ndarray:
        """Identity transforms, ``(12m,)``: the parameters with zero displacement."""
        return affine_params(identity_transforms(self.n_handles))

    def _check_p(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        if p.shape != (self.n_params,):
            raise ValueError(
                f"p has shape {p.shape} but this rig has {self.n_handles} handles "
                f"({self.n_params} parameters)"
            )
        return p

    def positions(self, p) -> np.ndarray:
        """Deformed positions ``(n, 3)`` for parameters ``p (12m,)``."""
        return (self.J @ self._check_p(p)).reshape(-1, 3)

    def displacement(self, p) -> np.ndarray:
        """Rig displacement ``u_r = J @ p - X.ravel()``, shape ``(3n,)``."""
        return self.J @ self._check_p(p) - self.X.ravel()

    def jacobian(self, p=None) -> sp.csr_matrix:
        """``du_r/dp``, shape ``(3n, 12m)``; constant, so ``p`` is ignored."""
        if p is not None:
            self._check_p(p)
        return self.J
