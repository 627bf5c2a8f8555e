"""The inner solves of a reduced frame (:class:`~secondary.subspace.ReducedSolver`): the
minimiser of the step energy in the subspace, by Anderson-accelerated local-global
iterations (ARAP with clusters) or by projected Newton with the full space's line search.

Both take the energy (:class:`ClusteredEnergy` or :class:`ProjectedEnergy`), the start,
the :class:`~secondary.subspace.ReducedSettings` (``iterations``, ``max_iterations``,
``tolerance``, ``acceleration``, ``armijo``, ``exact_rotations``) and ``scale``, which
turns a change of the reduced coordinates into the root-mean-square change of ``u_c``
over the body's size. Each returns the iterate, the iterations taken, the failure
(``None``, ``"max_iterations"``, ``"line_search"``) and the last change.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..line_search import backtracking
from ..tolerances import ENERGY_ROUND_OFF

__all__ = ["local_global", "newton"]


def local_global(energy, Z, reduced, scale: float):
    """Local-global iterations, Anderson-accelerated (window ``acceleration``): the
    fixed point is the same; the history restarts whenever the residual grows.
    Returns (Z, iterations, failure reason or None, change)."""
    r = reduced
    n = r.iterations or r.max_iterations
    m = r.acceleration
    change = np.inf
    G_hist, F_hist = [], []  # images and residuals of the last iterates
    prev = np.inf
    for k in range(1, n + 1):
        G = energy.local_global(Z, exact_rotations=r.exact_rotations)
        F = G - Z
        res = float(np.sqrt(np.vdot(F, F)))
        change = res / scale
        if r.iterations is None and change <= r.tolerance:
            return G, k, None, change
        if m and res > prev:
            G_hist, F_hist = [], []
        prev = res
        if m:
            G_hist.append(G.ravel())
            F_hist.append(F.ravel())
            if len(F_hist) > m + 1:
                G_hist.pop(0)
                F_hist.pop(0)
        if m and len(F_hist) > 1:
            Fh, Gh = np.array(F_hist), np.array(G_hist)
            dF, dG = Fh[1:] - Fh[:-1], Gh[1:] - Gh[:-1]  # (j, d)
            Z = (G.ravel() - _anderson_weights(dF, F.ravel()) @ dG).reshape(Z.shape)
        else:
            Z = G
    return Z, n, None if r.iterations is not None else "max_iterations", change


#: Anderson's normal equations are used while their matrix's condition number (estimated
#: from its diagonal pivots) stays below this; least squares beyond it
ANDERSON_CONDITION = 1e10


def _anderson_weights(dF: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(j,) ``argmin_g |dF^T g - f|``: the normal equations (j <= 6 unknowns, several
    times cheaper than a least-squares solve), least squares when they are
    ill-conditioned (numpy's small-matrix routines: scipy's wrappers cost more than the
    arithmetic here)."""
    A = dF @ dF.T
    try:
        d = np.diagonal(np.linalg.cholesky(A))
        if d.min() > 0 and (d.max() / d.min()) ** 2 < ANDERSON_CONDITION:
            return np.linalg.solve(A, dF @ f)
    except np.linalg.LinAlgError:
        pass
    return np.linalg.lstsq(dF.T, f, rcond=None)[0]


def newton(energy, z, reduced, scale: float, min_step: float):
    """Projected Newton with the full space's backtracking line search
    (:func:`secondary.line_search.backtracking` on the energy's ``difference``).

    Returns (z, iterations, failure reason or None, change, the largest energy change
    of an accepted step or -inf). A step the line search cannot take ends the solve
    with ``"line_search"`` and the last iterate, unless the decrease it predicts is
    below the round-off of the energy (``ENERGY_ROUND_OFF``, as in the full space):
    then it is as converged as double precision allows."""
    r = reduced
    n = r.iterations or r.max_iterations
    shape = z.shape
    change, max_dE = np.inf, -np.inf
    E = energy
    for k in range(1, n + 1):
        g = E.gradient(z)
        H = E.hessian(z)
        try:
            d = -sla.cho_solve(sla.cho_factor(H), g.ravel()).reshape(shape)
        except np.linalg.LinAlgError:
            d = -sla.solve(H + 1e-12 * np.trace(H) * np.eye(len(H)), g.ravel(),
                           assume_a="sym").reshape(shape)
        step_norm = float(np.linalg.norm(d)) / scale
        if step_norm <= r.tolerance * 1e-3:
            return z, k, None, step_norm, max_dE
        slope = float(np.sum(g * d))
        a, dE = backtracking(E, z, d, slope, 1.0, r.armijo, min_step)
        if a is None:
            lost = 0.0 <= -slope <= ENERGY_ROUND_OFF * max(abs(E.energy(z)),
                                                           np.finfo(float).tiny)
            return z, k, None if lost else "line_search", step_norm, max_dE
        z = z + a * d
        max_dE = max(max_dE, dE)
        change = a * step_norm
        if r.iterations is None and change <= r.tolerance:
            return z, k, None, change, max_dE
    return z, n, None if r.iterations is not None else "max_iterations", change, max_dE
