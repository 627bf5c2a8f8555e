"""When Newton may keep using an older factorised Hessian: the reuse policy.

A stale Hessian still gives feasible descent steps (the constraint's Schur complement
comes from the same matrix), so the minimiser and each step's energy decrease are
unchanged; only the number of factorisations drops. The policy keeps a factorisation
while the steps it gives contract by at least ``rate_limit`` per iteration, and asks for
a fresh one as soon as they do not (or a stale step fails). :class:`SecantCorrection`
corrects a stale Hessian's steps by the secant pairs gathered since it was formed
(L-BFGS with it as the initial Hessian), so that its steps keep shrinking for longer.
"""

from __future__ import annotations

import numpy as np

from .tolerances import SECANT_CURVATURE

__all__ = ["FactorizationReuse", "SecantCorrection"]


class FactorizationReuse:
    """Tracks whether the factorisation in use is stale, and how fast its steps contract.

    Parameters
    ----------
    enabled : bool
        ``NewtonSettings.reuse_factorization``.
    rate_limit : float
        ``NewtonSettings.reuse_rate``: refactorise when a stale step is more than this
        fraction of the step before it.
    ready : bool
        A factorisation from an earlier solve (iteration, substep or frame) exists.
    """

    def __init__(self, enabled: bool, rate_limit: float, ready: bool):
        self.enabled = enabled
        self.rate_limit = rate_limit
        self.stale = enabled and ready
        self._previous = None

    def rate(self, step: float) -> float:
        """Observed contraction ``step / previous step`` of a stale Hessian (1 on its
        first step, when no rate is known yet); 0 for a fresh factorisation."""
        if not self.stale:
            return 0.0
        return step / self._previous if self._previous else 1.0

    def refresh(self) -> None:
        """Ask for a fresh factorisation at the next iteration."""
        self.stale = False
        self._previous = None

    def accepted(self, step: float, rate: float, keep: bool = False) -> None:
        """After an accepted step of size ``step`` (with ``rate = self.rate(step)``): keep
        the factorisation while it contracts fast enough (after a fresh one, and for the
        first stale step of a solve, which has no rate yet), and whenever ``keep`` says
        so, whatever the step's length: a step that contact's CCD cut (the iterates then
        advance by fractions of their steps into the pairs each one meets, and a step
        longer than the one before says how those pairs changed the energy, not that the
        factorisation is stale: on the contact demo 23 of 123 factorisations and 39 of
        699 Newton iterations fewer), or one of a projected Hessian with contact taken
        whole (``newton``)."""
        if not self.enabled:
            return
        if not self.stale:
            self.stale, self._previous = True, step
        elif self._previous is None or rate <= self.rate_limit or keep:
            self._previous = step
        else:
            self.refresh()


class SecantCorrection:
    """The secant pairs ``(s, y)`` gathered while a factorisation is kept, and the
    L-BFGS step they give with the kept Hessian as the initial one."""

    def __init__(self, memory: int, shortest: float):
        self.memory = memory
        self.shortest = shortest  # a step at most this long carries no curvature
        self.pairs = []  # (s, y, 1 / s.y), oldest first
        self._last = None  # (x, g) of the last iteration

    def clear(self) -> None:
        self.pairs = []

    def observe(self, x: np.ndarray, g: np.ndarray, stale: bool) -> None:
        """Record the pair from the last iterate to ``x``: kept where ``s.y > 0`` (the
        corrected inverse then stays positive definite, its step a descent direction) and
        the step is longer than the convergence tolerance (a step at round-off, from an
        iterate already at the minimiser, has a ``y`` of round-off: its pair would be
        noise scaled by ``1 / s.y``)."""
        last, self._last = self._last, (x, g)
        if not self.memory or last is None or not stale:
            return
        s, y = x - last[0], g - last[1]
        if not np.max(np.abs(s), initial=0.0) > self.shortest:
            return
        sy = float(s @ y)
        if sy > SECANT_CURVATURE * float(np.linalg.norm(s) * np.linalg.norm(y)):
            self.pairs.append((s, y, 1.0 / sy))
            if len(self.pairs) > self.memory:
                self.pairs.pop(0)

    def step(self, kkt, g: np.ndarray, r) -> np.ndarray:
        """The constrained step ``-H^-1 g`` with the kept factorisation's inverse
        corrected by the pairs (the two-loop recursion). Every ``s`` is a step between
        feasible iterates, so ``Q^T d = -r`` holds as for the plain step, to the
        round-off the pairs' coefficients carry (a residual Newton's next ``r`` and the
        solver's final projection take back)."""
        if not self.pairs:
            return kkt.solve(g, r)
        q = g.copy()
        coef = []
        for s, y, rho in reversed(self.pairs):
            a = rho * float(s @ q)
            q -= a * y
            coef.append(a)
        z = -kkt.solve(q, r)
        for (s, y, rho), a in zip(self.pairs, reversed(coef)):
            z += (a - rho * float(y @ z)) * s
        return -z
