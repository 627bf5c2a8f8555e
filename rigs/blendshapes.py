"""Blend-shape rigs: the displacement is linear in the shape weights.

``u_r(w) = sum_k w_k * deltas_k``, so the Jacobian is the shape basis itself,
``J = [deltas_0.ravel(), ..., deltas_{k-1}.ravel()]`` of shape ``(3n, k)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = ["BlendShapeRig"]


@dataclass(frozen=True, eq=False)
class BlendShapeRig:
    """A blend-shape rig.

    Parameters
    ----------
    X : (n, 3) float
        Rest positions.
    deltas : (k, n, 3) float
        Offsets of each target shape from the rest shape.

    Attributes
    ----------
    J : (3n, k) scipy.sparse.csr_matrix
        The shape basis (exact zeros not stored: targets are usually local).
    """

    X: np.ndarray
    deltas: np.ndarray
    J: sp.csr_matrix = field(init=False, repr=False)

    def __post_init__(self):
        X = np.asarray(self.X, dtype=float)
        D = np.asarray(self.deltas, dtype=float)
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError(f"X must have shape (n, 3), got {X.shape}")
        if D.ndim != 3 or D.shape[1:] != X.shape:
            raise ValueError(
                f"deltas must have shape (k, {X.shape[0]}, 3) to match X, got {D.shape}"
            )
        for name, a in (("X", X), ("deltas", D)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} has {np.count_nonzero(~np.isfinite(a))} non-finite values")
            a.setflags(write=False)
        object.__setattr__(self, "X", X)
        object.__setattr__(self, "deltas", D)
        J = sp.csr_matrix(D.reshape(D.shape[0], -1).T)
        J.eliminate_zeros()
        object.__setattr__(self, "J", J)

    @property
    def n_params(self) -> int:
        return self.deltas.shape[0]

    def rest_params(self) -> np.ndarray:
        """All weights zero, ``(k,)``."""
        return np.zeros(self.n_params)

    def _check_p(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        if p.shape != (self.n_params,):
            raise ValueError(f"p has shape {p.shape} but the rig has {self.n_params} shapes")
        return p

    def displacement(self, p) -> np.ndarray:
        """``u_r = J @ p``, shape ``(3n,)``."""
        return self.J @ self._check_p(p)

    def positions(self, p) -> np.ndarray:
        """``X + sum_k p_k deltas_k``, shape ``(n, 3)``."""
        return self.X + self.displacement(p).reshape(-1, 3)

    def jacobian(self, p=None) -> sp.csr_matrix:
        """The shape basis ``(3n, k)``; constant, so ``p`` is ignored."""
        if p is not None:
            self._check_p(p)
        return self.J
