"""Backtracking line search on an exact energy difference (Armijo condition)."""

from __future__ import annotations

import numpy as np

__all__ = ["backtracking", "accepts_full_step"]


def backtracking(problem, x: np.ndarray, d: np.ndarray, slope: float, a: float,
                 armijo: float, min_step: float):
    """Halve the step length from ``a`` until ``E(x + a d) - E(x) <= armijo a min(slope, 0)``.

    Parameters
    ----------
    problem : IncrementalPotential-like
        ``difference(x, d, a)`` gives ``E(x + a d) - E(x)``, computed term by term so
        that decreases near convergence are not lost in round-off.
    x, d : (N,) float
        Iterate and search direction.
    slope : float
        ``g . d``, the directional derivative (negative for a descent direction).
    a : float
        First trial step length.
    armijo, min_step : float
        Sufficient-decrease constant, and the length below which the search gives up.

    Returns
    -------
    (a, dE) : the accepted step length and energy change, or ``(None, None)``.
    """
    while a >= min_step:
        dE = problem.difference(x, d, a)
        if np.isfinite(dE) and dE <= armijo * a * min(slope, 0.0):
            return a, dE
        a *= 0.5
    return None, None


def accepts_full_step(problem, x: np.ndarray, d: np.ndarray, a: float):
    """The energy change of the step ``a d`` if it does not go uphill, else None.

    For a converged solve's last step: it is taken whole when it does not raise the
    energy, and dropped otherwise (it is below the tolerance either way).
    """
    dE = problem.difference(x, d, a)
    return dE if np.isfinite(dE) and dE <= 0.0 else None
