"""Dials an animator understands: a body's jiggle frequency and the damping ratio of it.

Instead of Young's modulus and a Rayleigh coefficient, a body is set by

- ``jiggle`` (Hz): the frequency of its first *constrained* mode, the lowest
  ``w^2`` of ``K0 x = w^2 M x`` subject to the solver's own constraint ``C x = 0``
  (``C = J^T M``, or ``J^T M Phi`` with momentum leaking): the slowest way the body can
  wobble about its rig. ``K0`` is the elastic Hessian at rest, linear in every stiffness
  parameter, so the material with all its moduli times ``s`` has ``w^2`` times ``s``:
  ``s = (2 pi jiggle)^2 / w^2`` puts the mode at the dial. With a fixed density,
  ``s`` grows as the square of the body's size, so a 1.3 mm and a 3 m body with the
  same dials move alike (in body sizes per second).
- ``damping_ratio``: the fraction of critical damping of that mode, by stiffness-
  proportional Rayleigh damping ``beta K`` (see :func:`stiffness_damping_for`).

A painted stiffness map (per-element ``mu``, ``lam`` or ``k``) keeps its shape: every
element is scaled by the same ``s``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .elastic import ElasticEnergy
from .integrators import step_form
from .linsolve import make_spd_solver
from .subspace.basis import constraint_matrix
from .constraint import orthonormal_rows
from .subspace.constrained_eigs import DENSE_LIMIT, constrained_lowest_modes
from .tolerances import (CONSISTENT_MODE_ITERATIONS, CONSISTENT_MODE_RTOL,
                         FREE_MODE_TOLERANCE, MODE_SHIFT)

#: a body's rigid motions: at most this many free modes are skipped
RIGID_MOTIONS = 6


__all__ = ["FirstMode", "first_constrained_mode", "stiffness_scale_for", "scale_stiffness",
           "stiffness_damping_for", "integrated_response", "STIFFNESS_PARAMETERS"]

#: the fields of a material that are stiffnesses (Pa): the rest Hessian is linear in them
#: (``Linear``, ``FixedCorotated``: Lame ``mu, lam``; ``StableNeoHookean``: ``mu`` and its
#: own ``lam = lam_lame + mu``, both linear; ``ARAP``: ``k``)
STIFFNESS_PARAMETERS = ("mu", "lam", "k")


@dataclass(frozen=True, eq=False)
class FirstMode:
    """The lowest constrained mode of a body about its rig.

    Attributes
    ----------
    omega2 : float
        ``w^2`` in (rad/s)^2.
    shape : (3n,) float
        The mode, ``shape^T M shape = 1`` (kg m^2 per m^2: M-normalised) and
        ``C shape = 0`` to round-off.
    free_modes : int
        Motions below it that the constraint leaves free and that do not deform the
        body (``w^2`` round-off of zero: a rigid turn about the only vertices that hold
        it, say), skipped: the first mode is the lowest that deforms it.
    """

    omega2: float
    shape: np.ndarray
    free_modes: int = 0

    @property
    def omega(self) -> float:
        """``w`` in rad/s."""
        return float(np.sqrt(self.omega2))

    @property
    def hz(self) -> float:
        """``w / (2 pi)`` in Hz."""
        return self.omega / (2.0 * np.pi)


def _check_tet(mesh, material) -> None:
    if getattr(mesh, "element_kind", None) != "tet" or \
            getattr(material, "element_kind", None) != "tet":
        raise ValueError(f"jiggle needs a tet material (a TetMesh with a hyperelastic "
                         f"material), got a {type(mesh).__name__} with "
                         f"{type(material).__name__}: set the stiffness of mass-spring "
                         "surfaces directly")


def _positive(value, name: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return v


def _ratio(value) -> float:
    v = float(value)
    if not (np.isfinite(v) and v >= 0):
        raise ValueError(f"damping_ratio must be >= 0 and finite, got {value!r}")
    return v


def first_constrained_mode(mesh, material, J, settings) -> FirstMode:
    """The lowest eigenpair of ``K0 x = w^2 M x`` with ``C x = 0``, as the solver sees it.

    Parameters
    ----------
    mesh : TetMesh
        At rest (m).
    material : secondary.materials.Material
        Stiffness parameters in Pa, floats or (t,) per element.
    J : (3n, p) array or sparse
        Rig Jacobian on the sim vertices.
    settings : SolverSettings
        ``density``, ``mass`` and ``momentum_leaking`` make ``M`` and ``C`` exactly as
        :class:`secondary.Solver` does (:func:`secondary.subspace.basis.constraint_matrix`).

    Raises
    ------
    ValueError
        For a mass-spring surface (jiggle needs a tet material); for a rig whose
        constraint leaves free only motions that do not deform the body (all of the
        lowest ``RIGID_MOTIONS + 1`` modes have ``w^2`` below ``FREE_MODE_TOLERANCE`` of
        the largest ``K_ii / m_i``), or that holds every dof. Up to ``RIGID_MOTIONS``
        free motions below a deforming mode are skipped (``FirstMode.free_modes``).
    """
    _check_tet(mesh, material)
    C, M, ml = constraint_matrix(mesh, J, settings)
    K = ElasticEnergy(mesh, material).hessian(mesh.X.ravel(), project=True)
    Q = orthonormal_rows(C)
    N = mesh.n_dofs
    if Q.shape[1] >= N:
        raise ValueError("the rig's constraint holds every dof of the body: it has no "
                         "secondary motion, so no jiggle frequency is defined")
    m = np.repeat(ml, 3)
    stiff = float(np.max(K.diagonal() / m))
    free_limit = FREE_MODE_TOLERANCE * stiff

    def lowest(count):
        count = min(count, N - Q.shape[1])
        if settings.mass == "lumped":
            return constrained_lowest_modes(K, m, Q, count)
        return _consistent_modes(K, sp.csr_matrix(M), m, Q, stiff, count)

    values, V = lowest(1)
    if not values[0] > free_limit:  # rigid motions the constraint does not hold: skip them
        values, V = lowest(RIGID_MOTIONS + 1)
    deforming = np.flatnonzero(values > free_limit)
    if not deforming.size:
        raise ValueError(f"the rig leaves the body free: its lowest {len(values)} "
                         f"constrained modes have w^2 up to {values.max():.1e} (rad/s)^2, "
                         f"round-off of zero beside the stiffest dof's {stiff:.1e} (motions "
                         "the rig's constraint does not hold and that do not deform the "
                         "body), so no jiggle frequency is defined; give the body a handle "
                         "that holds it, or set its stiffness directly")
    first = int(deforming[0])
    omega2, x = float(values[first]), V[:, first]
    if Q.shape[1]:
        x = x - Q @ (Q.T @ x)
    x = x / np.sqrt(x @ (M @ x))
    x.setflags(write=False)
    return FirstMode(omega2=omega2, shape=x, free_modes=first)


def _consistent_modes(K, M, m, Q, stiff, count: int = 1):
    """The ``count`` lowest pairs with a consistent mass: densely on a null-space basis
    (small), else subspace iteration from the lumped-mass modes with a Rayleigh-Ritz step
    each time (converged on the lowest of them)."""
    N = len(m)
    r = Q.shape[1]
    if N <= DENSE_LIMIT:
        Z = np.linalg.qr(Q, mode="complete")[0][:, r:] if r else np.eye(N)
        A = Z.T @ (K @ Z)
        B = Z.T @ (M @ Z)
        w, c = sla.eigh(0.5 * (A + A.T), 0.5 * (B + B.T), subset_by_index=(0, count - 1))
        return w, Z @ c
    b = min(count + 3, N - r)
    _, V = constrained_lowest_modes(K, m, Q, b)
    solver = make_spd_solver()
    solver.factor(sp.csc_matrix(K + MODE_SHIFT * stiff * M))
    KQ = np.asarray(solver.solve(Q)).reshape(N, -1) if r else None
    S = sla.cho_factor(Q.T @ KQ) if r else None
    last = np.inf
    for _ in range(CONSISTENT_MODE_ITERATIONS):
        Y = np.asarray(solver.solve(M @ V)).reshape(N, -1)
        if r:  # the KKT solve: stay in the constrained space
            Y = Y - KQ @ sla.cho_solve(S, Q.T @ Y)
        A = Y.T @ (K @ Y)
        B = Y.T @ (M @ Y)
        w, c = sla.eigh(0.5 * (A + A.T), 0.5 * (B + B.T))
        V = Y @ c
        if abs(w[count - 1] - last) <= CONSISTENT_MODE_RTOL * abs(w[count - 1]):
            break
        last = w[count - 1]
    return w[:count], V[:, :count]


def stiffness_scale_for(hz, mesh, material, J, settings) -> float:
    """The factor ``s`` by which every stiffness parameter of ``material`` is multiplied
    so that the body's first constrained mode is at ``hz`` (Hz):
    ``s = (2 pi hz)^2 / w^2`` (exact: the rest Hessian is linear in the moduli).

    Parameters are those of :func:`first_constrained_mode` (whose errors it raises).
    """
    hz = _positive(hz, "jiggle")
    mode = first_constrained_mode(mesh, material, J, settings)
    return float((2.0 * np.pi * hz) ** 2 / mode.omega2)


def scale_stiffness(material, s):
    """``material`` with every stiffness parameter (``STIFFNESS_PARAMETERS``: ``mu``,
    ``lam``, ``k``; floats or (t,) arrays) multiplied by ``s`` (> 0): the same Poisson
    ratio and painted map, ``s`` times as stiff.

    Raises
    ------
    ValueError
        For a non-positive ``s``, or a material with no such parameters.
    """
    s = _positive(s, "stiffness scale")
    names = [f.name for f in dataclasses.fields(material) if f.name in STIFFNESS_PARAMETERS] \
        if dataclasses.is_dataclass(material) else []
    if not names:
        raise ValueError(f"{type(material).__name__} has no stiffness parameters "
                         f"({', '.join(STIFFNESS_PARAMETERS)}) to scale")
    return dataclasses.replace(material, **{n: s * np.asarray(getattr(material, n))
                                            for n in names})


def stiffness_damping_for(damping_ratio, hz) -> float:
    """Rayleigh stiffness coefficient ``beta`` (s) giving the mode at ``hz`` (Hz) the
    damping ratio ``damping_ratio`` (fraction of critical, >= 0): ``beta = 2 zeta / w``.

    The solver adds ``h/2 |u_c - u_c,ref|^2_(beta K_R)`` to each step's energy
    (:mod:`secondary.incremental_potential`), a force ``-beta K_R v_c`` on the
    secondary velocity; ``K_R`` is the rest stiffness turned with each element, so
    about the rig and for small motions it is ``K0``, and the mode
    ``x'' + beta w^2 x' + w^2 x = 0`` has ``2 zeta w = beta w^2``.

    Why stiffness-proportional: a mode at ``w`` gets ``zeta = beta w / 2``, so faster
    modes (ripples, mesh-scale buzz) die sooner while the slow jiggle the dial sets
    lives on, as flesh does; mass damping (``alpha M``, ``zeta = alpha / (2 w)``) would
    damp the slow, large, rigid-looking follow-through most and leave the buzz.

    The integrator damps too: backward Euler adds about ``w h / 2`` (``h`` the
    substep; 0.04 at 3 Hz and 240 steps a second, 0.39 at 24), BDF2 far less
    (:func:`integrated_response` gives what a time step shows). ``beta`` is not
    corrected for it.
    """
    zeta = _ratio(damping_ratio)
    return 2.0 * zeta / (2.0 * np.pi * _positive(hz, "jiggle"))


def integrated_response(hz, damping_ratio, time_step, integrator="backward_euler"):
    """What a mode of natural frequency ``hz`` (Hz) and damping ratio ``damping_ratio``
    shows when integrated with steps of ``time_step`` (s) by ``integrator`` (equal steps,
    a linear mode): ``(hz, damping_ratio)`` of the discrete motion.

    Each continuous root ``lambda`` of ``x'' + 2 zeta w x' + w^2 x = 0`` becomes the
    principal root ``z`` of the method's ``z^2 (1 - h_e lambda) - a z + b = 0``
    (:func:`secondary.integrators.step_form`), ``s = log(z) / h``; the pair ``s_1, s_2``
    is read back as ``w_d^2 = s_1 s_2``, ``zeta_d = -(s_1 + s_2) / (2 w_d)`` (``w_d``
    the natural frequency, not the damped one). Undamped, backward Euler shows
    ``zeta_d ~ w h / 2`` and BDF2 ``zeta_d ~ (w h)^3 / 4`` (at 3 Hz and 1/240 s: 0.039
    and 1.2e-4; at 1/24 s: 0.34 and 0.054).

    Raises
    ------
    ValueError
        For an unknown integrator, or a non-positive frequency or step.
    """
    w = 2.0 * np.pi * _positive(hz, "jiggle")
    zeta = _ratio(damping_ratio)
    h = _positive(time_step, "time_step")
    form = step_form(integrator, h, h)
    lam = w * (-zeta + np.sqrt(complex(zeta * zeta - 1.0)) * np.array([1.0, -1.0]))
    s = np.empty(2, dtype=complex)
    for i, l in enumerate(lam):
        z = np.roots([1.0 - form.h * l, -form.a, form.b]) if form.two_step else \
            np.array([1.0 / (1.0 - h * l)])
        z = z[np.argmin(np.abs(z - np.exp(l * h)))]
        s[i] = np.log(z) / h
    wd = float(np.sqrt(np.real(s[0] * s[1])))
    return wd / (2.0 * np.pi), float(-np.real(s[0] + s[1]) / (2.0 * wd))
