"""Newton's method on a linearly constrained energy, with backtracking line search.

Each iteration: gradient ``g`` and projected (PSD) Hessian ``H``; the constrained
Newton step ``d`` from the KKT system (``Q^T d = -Q^T x``, so the iterate also returns
onto the constraint if it was off); a backtracking line search on the exact energy
difference with the Armijo condition ``E(x + a d) - E(x) <= c a g.d``; stop when the
distance left to the minimiser is bounded by a fraction of the body's size (scale-free
and unit-free):

    max_i |d_i| <= tolerance * length_scale * (1 - theta)

With the exact Hessian, freshly factorised, Newton converges quadratically and its step
is the distance left (``theta = 0``). With a projected or a reused (stale) Hessian it
converges only linearly, at a rate ``theta`` observed from the last steps; the iterates
then contract like a geometric series, whose remainder from ``x_k`` is at most
``|d_k| / (1 - theta)``, so the test bounds the error whatever the rate (at
``theta = 0.96`` it asks for a step 25 times smaller). Without an observed rate (the
first step of a projected solve) it does not stop. It also stops when the decrease the
step predicts is below the round-off of the energy itself, at the iteration cap, and
early when the observed rate says the cap cannot be reached (a solve that is not
converging goes back to the caller, which retries with substeps, without spending the
whole cap). Every accepted step lowers the energy.

A kept (stale) factorisation's steps are corrected by the secant pairs ``(s, y)`` of the
iterations since it was formed (L-BFGS with the stale Hessian as the initial one, the
two-loop recursion; pairs with ``s.y <= 0`` are skipped, so the direction stays a descent
direction): on the reference fish the chord steps of a factorisation from the frame
before grew at the third iteration and forced a new factorisation almost every frame;
with the correction they keep shrinking and one factorisation lasts several frames.
A kept factorisation's step that could be taken only in part (the inversion-free bound
or the line search would cut it below ``STALE_MIN_ALPHA`` of its length) is not crawled
along: Newton refactorises instead (a walking character's frames started with two to
four such steps, cut to 2e-4 to 0.02, before a fresh Hessian finished the frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .factor_reuse import FactorizationReuse, SecantCorrection
from .line_search import accepts_full_step, backtracking
from .linsolve import NotPositiveDefinite
from .tolerances import (DEFAULT_MAX_ITERATIONS, ENERGY_ROUND_OFF, MIN_SAFE_STEP,
                         RATE_WINDOW, STALE_MIN_ALPHA, STALL_CHECK_AFTER)

__all__ = ["NewtonSettings", "NewtonResult", "newton"]


#: the Hessians tried in turn, for each ``NewtonSettings.projection``
HESSIANS = {"auto": ("none", "mass", "psd"), "always": ("psd",)}


@dataclass(frozen=True)
class NewtonSettings:
    """Parameters of :func:`newton`.

    Attributes
    ----------
    tolerance : float
        Converged when the distance left to the minimiser (the largest Newton-step entry,
        over ``1 - theta`` where the convergence is linear at rate ``theta``) is below
        ``tolerance`` times the length scale (the body's bounding-box diagonal).
    max_iterations : int
        Iteration cap per solve (default ``DEFAULT_MAX_ITERATIONS``). Past
        ``STALL_CHECK_AFTER`` iterations a solve whose observed rate cannot reach the
        tolerance within the cap stops early (reason ``"max_iterations"``).
    armijo : float
        Sufficient-decrease constant ``c`` of the line search.
    min_step : float
        The line search gives up below this step length.
    inversion_aware : bool
        Limit the first trial step so that no element inverts (for energies such as
        stable neo-Hookean whose Newton steps can fold elements over).
    projection : str
        ``"auto"`` (default): the exact Hessian whenever the whole Hessian is positive
        definite (its Cholesky factorisation succeeds; the mass term usually makes it
        so); where it is not, the "mass" projection (each element's eigenvalues kept
        above minus its share of the mass, which changes only the elements the mass
        cannot carry), then the per-element PSD projection as the last resort.
        ``"always"``: always the per-element PSD projection. All give descent
        directions and the same minimiser; the exact Hessian keeps Newton's quadratic
        convergence, where projection (which clamps every compressed element's
        negative modes) makes it linear: on the elephant scene 4 to 5 iterations a
        frame instead of 8 to 13.
    reuse_factorization : bool
        Keep using the last factorised Hessian (from an earlier iteration, substep or
        frame) while the steps it gives shrink fast enough, and refactorise when they
        do not. A stale Hessian still gives feasible descent steps (the constraint's
        Schur complement comes from the same matrix), so the minimiser and the energy
        decrease are unchanged; only the number of factorisations drops.
    reuse_rate : float
        Refactorise when a step with a stale Hessian is more than this fraction of the
        step before it. 1.0 (it was 0.8, and 0.5 before that): with the secant
        correction (``secant_memory``) a stale Hessian's steps keep shrinking, if slowly,
        while an iteration costs about a tenth of a factorisation, so only a growing
        step refactorises (the reference fish's first 12 frames: 9 factorisations at
        0.8 and 0.9 against 3 at 1.0). A step that contact's CCD cuts keeps the
        factorisation whatever its length (:meth:`FactorizationReuse.accepted`). With a
        stale Hessian the convergence test asks for
        ``step <= tolerance * (1 - rate)`` (the distance left to the minimiser of a
        contraction with that rate is at most ``step * rate / (1 - rate)``).
    secant_memory : int
        Secant pairs (at most) correcting a stale Hessian's steps, L-BFGS style; 0: the
        plain stale (chord) step. 8 by default (3, 5 and 8 measured alike on the fish).
    """

    tolerance: float = 1e-6
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    armijo: float = 1e-4
    min_step: float = 1e-10
    inversion_aware: bool = False
    projection: str = "auto"
    reuse_factorization: bool = True
    reuse_rate: float = 1.0
    secant_memory: int = 8

    def __post_init__(self):
        if not self.tolerance > 0:
            raise ValueError(f"tolerance must be positive, got {self.tolerance}")
        if self.projection not in ("auto", "always"):
            raise ValueError(f"projection must be 'auto' or 'always', got {self.projection!r}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations must be at least 1, got {self.max_iterations}")
        if isinstance(self.secant_memory, bool) or not isinstance(self.secant_memory, int) \
                or self.secant_memory < 0:
            raise ValueError(f"secant_memory must be a whole number >= 0, got "
                             f"{self.secant_memory!r}")


@dataclass
class NewtonResult:
    """Outcome of one Newton solve.

    Attributes
    ----------
    x : (N,) float
        The last iterate.
    iterations : int
        Newton iterations taken (Hessian factorisations).
    converged : bool
    reason : str
        ``"converged"``, ``"max_iterations"``, ``"line_search"``, ``"not_finite"`` or
        ``"not_positive_definite"``.
    decreases : list of float
        Energy change of every accepted step (each <= 0).
    step_norms : list of float
        ``max |d|`` of every iteration, in units of the length scale.
    alphas : list of float
        Line-search step length of every accepted step.
    projected : int
        Iterations that used the per-element PSD-projected Hessian.
    factorizations : int
        Hessians factorised (iterations minus those that reused a factorisation).
    stale : list of bool
        Whether each accepted step (of ``alphas``) came from a kept factorisation.
    """

    x: np.ndarray
    iterations: int
    converged: bool
    reason: str
    decreases: list = field(default_factory=list)
    step_norms: list = field(default_factory=list)
    alphas: list = field(default_factory=list)
    projected: int = 0
    factorizations: int = 0
    stale: list = field(default_factory=list)


def newton(problem, x0: np.ndarray, kkt, length_scale: float,
           settings: NewtonSettings = NewtonSettings()) -> NewtonResult:
    """Minimise ``problem`` from ``x0`` subject to the constraint held by ``kkt``.

    Parameters
    ----------
    problem : IncrementalPotential-like
        ``gradient(x)``, ``hessian(x)``, ``difference(x, d, a)`` and ``max_step(x, d)``.
    x0 : (N,) float
        Starting point.
    kkt : KKTSolver
        Factorises ``H`` and solves the constrained step.
    length_scale : float
        The body's size, for the scale-free convergence test.
    """
    x = np.array(x0, dtype=float)
    Q = kkt.constraint.Q
    result = NewtonResult(x=x, iterations=0, converged=False, reason="max_iterations")
    tol = settings.tolerance * length_scale
    reuse = FactorizationReuse(settings.reuse_factorization, settings.reuse_rate, kkt.ready)
    mode = "unknown"  # the Hessian of a factorisation kept from an earlier solve
    begin_iteration = getattr(problem, "begin_iteration", None)  # contact's stiffness
    secants = SecantCorrection(settings.secant_memory, tol)
    g, g_at = None, None  # the gradient, and the iterate it is of
    with_contact = getattr(problem, "contact", None) is not None
    for it in range(settings.max_iterations):
        if begin_iteration is not None:
            begin_iteration(x)
            g_at = None  # the contact stiffness may change the gradient at the same x
        if g_at is not x:
            g, g_at = problem.gradient(x), x
        if not np.all(np.isfinite(g)):
            result.reason = "not_finite"
            break
        secants.observe(x, g, reuse.stale)
        if not reuse.stale:
            secants.clear()  # the pairs corrected the factorisation being replaced
            mode = _factor(problem, x, kkt, settings)
            if mode is None:
                result.reason = "not_positive_definite"
                break
            result.factorizations += 1
            if mode != "none":
                result.projected += 1
        result.iterations = it + 1
        r = Q.T @ x if Q.shape[1] else None
        d = secants.step(kkt, g, r)  # no pairs (a fresh factorisation): the plain step
        if not np.all(np.isfinite(d)):
            if reuse.stale:  # try again with a fresh Hessian
                reuse.refresh()
                continue
            result.reason = "not_finite"
            break
        step = float(np.max(np.abs(d))) if len(d) else 0.0
        result.step_norms.append(step / length_scale)
        rate = reuse.rate(step)
        if not getattr(problem, "hessian_exact", True) and mode == "none":
            mode = "psd"  # a projected barrier Hessian converges linearly: observe the rate
        theta = _contraction(result.step_norms, reuse.stale, rate, mode)
        # the distance left from x is at most step / (1 - theta) (a geometric series)
        # (a zero step: the constrained gradient is zero, x is the minimiser whatever
        # the rate; the compiled kernels give exact zeros at an exact rest state)
        done = step <= tol * (1.0 - theta) if theta < 1.0 else step == 0.0
        if not done and _hopeless(result.step_norms, settings, it):
            break
        slope = float(g @ d)
        if with_contact and not done and slope >= 0.0:
            # not a descent direction: the step of an iterate off the constraint (a held
            # contact start) returns onto it too, and that return raises the energy more
            # than the descent lowers it. No trial can pass but on round-off (the line
            # search halved such steps 30 times, an energy each, 12 times on the contact
            # demo): a kept factorisation is refreshed, a fresh one's iterate is as far
            # as its steps go (the predicted decrease is not positive, as below)
            if reuse.stale:
                reuse.refresh()
                continue
            result.converged = True
            result.reason = "converged"
            break
        a = 1.0
        if settings.inversion_aware:
            # start where no element inverts; where the rig itself drives elements
            # through inversion that start would stall Newton, and an energy that is
            # defined for inverted elements (stable neo-Hookean) can take the full step
            a_safe = problem.max_step(x, d)
            if reuse.stale and not done and a_safe < STALE_MIN_ALPHA:
                # a kept factorisation's step that inverts elements long before its end:
                # a fresh Hessian's step is worth its factorisation
                reuse.refresh()
                continue
            a = a_safe if a_safe >= MIN_SAFE_STEP else 1.0
        cut = False  # the step cut by CCD short of where the line search would start
        if with_contact:
            # contact: start from the largest collision-free step (CCD), so every
            # iterate stays intersection-free
            a_free = problem.collision_free_step(x, d)
            cut, a = a_free < a, min(a, a_free)
        if done:  # converged: take the full step only if it does not go uphill
            dE = accepts_full_step(problem, x, d, a)
        else:
            # a kept factorisation's step is not cut below STALE_MIN_ALPHA of its start
            # (where it would be, a fresh factorisation pays for itself)
            floor = max(settings.min_step, STALE_MIN_ALPHA * a) if reuse.stale \
                else settings.min_step
            a, dE = backtracking(problem, x, d, slope, a, settings.armijo, floor)
        accepted = dE is not None
        if accepted:
            x = x + a * d
            result.decreases.append(dE)
            result.alphas.append(a)
            result.stale.append(reuse.stale)
        if done:
            result.converged = True
            result.reason = "converged"
            break
        if not accepted:
            if reuse.stale:  # a stale Hessian that cannot descend: refactorise and go on
                reuse.refresh()
                continue
            if -slope <= ENERGY_ROUND_OFF * max(abs(problem.energy(x)), np.finfo(float).tiny):
                # the predicted decrease is below what the energy can resolve: as
                # converged as double precision allows
                result.converged = True
                result.reason = "converged"
                break
            result.reason = "line_search"
            break
        was_stale = reuse.stale
        # with contact, a projected Hessian's (mass or PSD) step taken whole keeps its
        # factorisation whatever its length: the projection drops the negative curvature
        # the iterates follow off a saddle (an ear buckling on the head), so its fresh
        # steps are short and the secant-corrected ones after them longer; refactorising
        # at each growth gave a short fresh step again (on the contact demo, with the
        # rule above, CHOLMOD factorisations 101 -> 86 a shot)
        keep = cut or (with_contact and a == 1.0 and mode in ("mass", "psd"))
        reuse.accepted(step, rate, keep)
        if was_stale and a < STALE_MIN_ALPHA:
            reuse.refresh()  # a kept factorisation's short step: the next one is fresh
    result.x = x
    return result


def _contraction(step_norms, stale: bool, stale_rate: float, mode: str) -> float:
    """The rate ``theta`` at which the iterates contract, for the convergence test.

    0 for a fresh exact Hessian (quadratic convergence). A stale Hessian: the contraction
    of its steps since it was factorised (``stale_rate``; 1, meaning unknown, on its
    first step). A fresh projected one: the larger of the last two step ratios (one
    lucky ratio does not stop the solve), 1 when fewer than two steps are known.
    """
    if stale:
        return stale_rate
    if mode == "none":
        return 0.0
    if len(step_norms) < 2 or step_norms[-2] <= 0.0:
        return 1.0
    ratios = [b / a for a, b in zip(step_norms[-3:-1], step_norms[-2:]) if a > 0.0]
    return max(ratios)


def _hopeless(step_norms, settings: NewtonSettings, it: int) -> bool:
    """Past ``STALL_CHECK_AFTER`` iterations: whether the rate observed over the last
    ``RATE_WINDOW`` steps (their geometric mean ratio) cannot bring the step below the
    tolerance within the iterations left (or the steps do not shrink at all)."""
    if it + 1 < STALL_CHECK_AFTER or len(step_norms) <= RATE_WINDOW:
        return False
    first, last = step_norms[-1 - RATE_WINDOW], step_norms[-1]
    if not (first > 0.0 and last > 0.0):
        return False
    theta = (last / first) ** (1.0 / RATE_WINDOW)
    if theta >= 1.0:
        return True
    target = settings.tolerance * (1.0 - theta)
    if last <= target:
        return False
    needed = np.log(target / last) / np.log(theta)
    return needed > settings.max_iterations - (it + 1)


def _factor(problem, x, kkt, settings):
    """Factorise the first Hessian of the settings' sequence that is positive definite;
    returns its projection mode, or None when none is."""
    modes = [m for m in HESSIANS[settings.projection]
             if m != "mass" or getattr(problem, "mass_projection", False)]
    for mode in modes:
        try:
            H = problem.hessian(x, project=mode)
            if not np.all(np.isfinite(H.data)):  # exactly degenerate elements
                raise NotPositiveDefinite("the Hessian has non-finite entries")
            kkt.factor(H)
            return mode
        except (NotPositiveDefinite, np.linalg.LinAlgError):
            # LinAlgError: an eigendecomposition of the "mass" projection that failed
            continue
    return None
