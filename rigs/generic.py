"""The rig interface, and a generic rig whose Jacobian is taken by finite differences.

Every rig in :mod:`rigs` offers the same few members (:class:`Rig`): rest positions
``X (n, 3)``, ``n_params``, ``rest_params()``, ``positions(p) -> (n, 3)``,
``displacement(p) -> u_r (3n,)`` and ``jacobian(p=None) -> J (3n, n_params)`` as a
``scipy.sparse.csr_matrix``.

:class:`FiniteDifferenceRig` is the fallback for rigs without an analytic Jacobian (a
black-box deformer): central differences with a relative step, ``2 * n_params``
evaluations of the deformer per Jacobian. Complementary Dynamics only needs ``J`` at
the rig's parameters, so it is evaluated once (at ``p0``) and cached.
"""

from __future__ import annotations

from typing import Callable, Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

__all__ = ["Rig", "FiniteDifferenceRig"]


@runtime_checkable
class Rig(Protocol):
    """What the solver needs from a rig."""

    X: np.ndarray

    @property
    def n_params(self) -> int: ...

    def rest_params(self) -> np.ndarray: ...

    def positions(self, p) -> np.ndarray: ...

    def displacement(self, p) -> np.ndarray: ...

    def jacobian(self, p=None) -> sp.csr_matrix: ...


class FiniteDifferenceRig:
    """A rig given only by its deformer, ``fn(p) -> positions (n, 3)``.

    Parameters
    ----------
    fn : callable
        ``fn(p (k,)) -> (n, 3)`` deformed positions.
    X : (n, 3) float
        Rest positions (the displacement is ``fn(p) - X``).
    p0 : (k,) float
        The rest (or default) parameters; ``jacobian()`` without an argument is taken
        there.
    rel_step : float
        Step ``h_k = rel_step * max(1, |p_k|)`` of the central differences: the error is
        O(h^2) in truncation and O(eps / h) in round-off, so ~1e-5 to 1e-6 suits double
        precision.
    """

    def __init__(self, fn: Callable, X, p0, rel_step: float = 1e-6):
        X = np.asarray(X, dtype=float)
        p0 = np.asarray(p0, dtype=float)
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError(f"X must have shape (n, 3), got {X.shape}")
        if p0.ndim != 1:
            raise ValueError(f"p0 must be a vector, got shape {p0.shape}")
        if not rel_step > 0:
            raise ValueError(f"rel_step must be positive, got {rel_step}")
        X.setflags(write=False)
        p0.setflags(write=False)
        self.fn = fn
        self.X = X
        self.p0 = p0
        self.rel_step = float(rel_step)
        self._J0 = None

    @property
    def n_params(self) -> int:
        return self.p0.shape[0]

    def rest_params(self) -> np.ndarray:
        return self.p0.copy()

    def _check_p(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        if p.shape != (self.n_params,):
            raise ValueError(f"p has shape {p.shape} but the rig has {self.n_params} parameters")
        return p

    def positions(self, p) -> np.ndarray:
        x = np.asarray(self.fn(self._check_p(p)), dtype=float)
        if x.shape != self.X.shape:
            raise ValueError(f"fn(p) returned shape {x.shape}, expected {self.X.shape}")
        return x

    def displacement(self, p) -> np.ndarray:
        return (self.positions(p) - self.X).ravel()

    def jacobian(self, p=None) -> sp.csr_matrix:
        """Central-difference Jacobian ``(3n, k)`` at ``p`` (default ``p0``, cached)."""
        if p is None:
            if self._J0 is None:
                self._J0 = self._fd_jacobian(self.p0)
            return self._J0
        return self._fd_jacobian(self._check_p(p))

    def _fd_jacobian(self, p) -> sp.csr_matrix:
        k = p.shape[0]
        cols = np.empty((self.X.size, k))
        for i in range(k):
            h = self.rel_step * max(1.0, abs(p[i]))
            e = np.zeros(k)
            e[i] = h
            cols[:, i] = (self.positions(p + e) - self.positions(p - e)).ravel() / (2.0 * h)
        J = sp.csr_matrix(cols)
        J.eliminate_zeros()
        return J
