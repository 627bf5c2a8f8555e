"""When Newton may keep using an older factorised Hessian: the reuse policy.

A stale Hessian still gives feasible descent steps (the constraint's Schur complement
comes from the same matrix), so the minimiser and each step's energy decrease are
unchanged; only the number of factorisations drops. The policy keeps a factorisation
while the steps it gives contract by at least ``rate_limit`` per iteration, and asks for
a fresh one as soon as they do not (or a stale step fails).
"""

from __future__ import annotations

__all__ = ["FactorizationReuse"]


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

    def accepted(self, step: float, rate: float) -> None:
        """After an accepted step of size ``step`` (with ``rate = self.rate(step)``): keep
        the factorisation while it contracts fast enough (after a fresh one, and for the
        first stale step of a solve, which has no rate yet)."""
        if not self.enabled:
            return
        if not self.stale:
            self.stale, self._previous = True, step
        elif self._previous is None or rate <= self.rate_limit:
            self._previous = step
        else:
            self.refresh()
