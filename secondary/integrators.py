"""Time integrators in incremental-potential form: backward Euler and BDF2.

Both make a step one minimisation of the same energy (:mod:`.incremental_potential`),

    E(u) = 1/2 |u - u_pred|_M^2 + h_e^2 Psi(X + u) + h_e/2 |u_c - u_c,ref|^2_D,

and differ only in the effective step ``h_e``, the prediction ``u_pred`` and the
damping reference ``u_c,ref``. With the coefficients ``(a, b, beta)`` of a linear
two-step method ``y_{n+1} - a y_n + b y_{n-1} = beta h f(y_{n+1})`` applied to
positions and velocities alike,

    h_e    = beta h
    u_pred = a u_n - b u_{n-1} + h_e (a v_n - b v_{n-1})
    u_c,ref = a u_c,n - b u_c,{n-1}
    v_{n+1} = (u_{n+1} - a u_n + b u_{n-1}) / h_e.

Backward Euler is ``(1, 0, 1)``: first order, and its numerical damping grows with
``h`` (the same jiggle at 24 fps keeps about half the amplitude it has at 240 fps).
BDF2 with the step ratio ``w = h / h_prev`` is ``a = (1 + w)^2 / (1 + 2 w)``,
``b = w^2 / (1 + 2 w)``, ``beta = (1 + w) / (1 + 2 w)`` (``4/3, 1/3, 2/3`` for equal
steps): second order, unconditionally stable, much less dissipative. It needs the state
of the step before; without one (the first step, a restart, or a step more than
``BDF2_MAX_STEP_RATIO`` times longer than the one before, past which variable-step BDF2
loses zero-stability) the step is a backward-Euler step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tolerances import BDF2_MAX_STEP_RATIO

__all__ = ["INTEGRATORS", "StepForm", "step_form"]

#: the integrators a :class:`secondary.SolverSettings` may name
INTEGRATORS = ("backward_euler", "bdf2")


@dataclass(frozen=True)
class StepForm:
    """One step's coefficients: ``u_{n+1} - a u_n + b u_{n-1} = h_e v_{n+1}``.

    Attributes
    ----------
    h : float
        Effective step ``h_e`` (s) that scales the elastic, external and damping terms.
    a, b : float
        Weights of the current and the previous state.
    """

    h: float
    a: float
    b: float

    @property
    def two_step(self) -> bool:
        return self.b != 0.0

    def prediction(self, u, v, u_prev, v_prev) -> np.ndarray:
        """``u_pred`` (N,) from the current and previous displacements (m) and velocities
        (m/s)."""
        if not self.two_step:
            return u + self.h * v
        return self.a * u - self.b * u_prev + self.h * (self.a * v - self.b * v_prev)

    def reference(self, u_c, u_c_prev) -> np.ndarray:
        """The damping term's reference secondary displacement ``u_c,ref`` (N,)."""
        return u_c if not self.two_step else self.a * u_c - self.b * u_c_prev

    def velocity(self, u_new, u, u_prev) -> np.ndarray:
        """``v_{n+1}`` (N,) from the new, current and previous displacements."""
        if not self.two_step:
            return (u_new - u) / self.h
        return (u_new - self.a * u + self.b * u_prev) / self.h


def step_form(integrator: str, h: float, h_prev: float) -> StepForm:
    """The coefficients of a step of length ``h`` (s) after one of length ``h_prev``.

    ``h_prev`` is 0 where there is no previous step (the start, or a restart): BDF2 then
    takes a backward-Euler step, as it does after a step more than
    ``BDF2_MAX_STEP_RATIO`` times shorter than this one.
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got "
                         f"{integrator!r}")
    if integrator == "backward_euler" or not h_prev > 0 or h > BDF2_MAX_STEP_RATIO * h_prev:
        return StepForm(h=h, a=1.0, b=0.0)
    w = h / h_prev
    d = 1.0 + 2.0 * w
    return StepForm(h=h * (1.0 + w) / d, a=(1.0 + w) ** 2 / d, b=w * w / d)
