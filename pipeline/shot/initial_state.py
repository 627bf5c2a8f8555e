"""How a character's secondary motion starts: at the first frame, and again after a rig cut.

The solver starts from rest unless told otherwise, so a character already moving at the
shot's first frame jolts: its rig carries momentum the body never had. Two remedies, per
character (docs/config.md, ``initial_velocity`` and ``preroll``):

- ``initial_velocity: rig``: the body starts on the rig, moving with it, at the rig's
  velocity over the first frame (a forward difference ``(u_r,1 - u_r,0) / dt`` of the
  sim vertices; the frame before may be across a cut). The solver's state is put one
  frame before the first on that straight path, so the first frame's step and the next
  see no change of velocity: no pop from the rig's momentum; only the rig's acceleration
  from there on makes the body move. Costs nothing.
- ``preroll: N``: N frames simulated before the first and not written. The body starts
  at rest, and the rig eases in to the first frame's pose and velocity along each sim
  vertex's straight path (velocity ``v0 s(tau)``, ``s = 3 tau^2 - 2 tau^3`` from 0 to 1
  over the N frames: no jump in velocity or acceleration). This also settles what a
  start at rest jolts into motion beyond the velocity (the rig's own strain with
  ``rest_shape: rest``, the sag of an accelerating body), at the cost of N frames. The
  stage's own frames before the first are not read: a long straight path is a poor
  stand-in for a character that turns fast at the first frame.

A restart after a rig cut (:meth:`secondary.Solver.rig_jump` above ``rig_cut``) starts the
same way, from the frame of the cut (the rig's velocity is then taken over the frame
after the cut).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from secondary.solver import SimulationError, SolverSettings

__all__ = ["ShotSolverSettings", "start", "describe", "INITIAL_VELOCITIES", "preroll_path",
           "rig_velocity"]

#: the choices of ``initial_velocity``
INITIAL_VELOCITIES = ("rest", "rig")


@dataclass(frozen=True)
class ShotSolverSettings(SolverSettings):
    """:class:`secondary.SolverSettings` with how a shot's character starts.

    Attributes
    ----------
    preroll : int
        Frames simulated before the first (and after a rig cut), not written.
    initial_velocity : str
        ``"rest"`` or ``"rig"`` (see the module docstring); not used with a preroll.
    """

    preroll: int = 0
    initial_velocity: str = "rest"

    def __post_init__(self):
        super().__post_init__()
        if self.preroll < 0:
            raise ValueError(f"preroll must be 0 or more frames, got {self.preroll}")
        if self.initial_velocity not in INITIAL_VELOCITIES:
            raise ValueError(f"initial_velocity must be one of {', '.join(INITIAL_VELOCITIES)}"
                             f", got {self.initial_velocity!r}")


def rig_velocity(rig_displacement, index: int, n_frames: int, dt: float) -> np.ndarray:
    """The rig's velocity (N,) (m/s) over frame ``index``: a forward difference, 0 at the
    last frame."""
    u0 = rig_displacement(index)
    if index + 1 >= n_frames:
        return np.zeros_like(u0)
    return (rig_displacement(index + 1) - u0) / dt


def preroll_path(u0: np.ndarray, v0: np.ndarray, dt: float, frames: int) -> list:
    """The rig displacements (N,) of a preroll of ``frames`` frames before ``u0``, first
    to last (the last is one frame before ``u0``): each sim vertex eases in along a
    straight line from rest to the velocity ``v0`` at ``u0``."""
    T = frames * dt
    out = []
    for k in range(frames, 0, -1):  # time t0 - k dt
        tau = 1.0 - k / frames
        # u(t) = u0 - v0 * integral_t^t0 s, with s = 3 tau^2 - 2 tau^3 over [0, T]
        out.append(u0 - v0 * T * (0.5 - tau ** 3 + 0.5 * tau ** 4))
    return out


def describe(settings) -> str:
    """How a character (re)starts, in words (for the rig cut's warning)."""
    preroll = getattr(settings, "preroll", 0)
    if preroll:
        return f"after a preroll of {preroll} frames"
    if getattr(settings, "initial_velocity", "rest") == "rig":
        return "moving with the rig"
    return "at rest on the rig"


def start(solver, settings, rig_displacement, index: int, n_frames: int,
          intervention: str | None = None, note: str | None = None,
          rig_parameters=None) -> None:
    """(Re)start ``solver`` for frame ``index`` of a character's frames.

    Parameters
    ----------
    solver : secondary.Solver
    settings : SolverSettings
        ``ShotSolverSettings`` for ``preroll`` and ``initial_velocity`` (plain settings
        start at rest, as before).
    rig_displacement : callable
        ``rig_displacement(i) -> (N,)`` of the character's frames.
    index, n_frames : int
        The frame to start at, and how many frames there are.
    intervention, note : str, optional
        The intervention's name and warning, reported with the frame (a restart).
    rig_parameters : callable, optional
        ``rig_parameters(i) -> (p,)`` with ``X + rig_displacement(i) = J p``: a start at
        rest is then given the parameters (a reduced solver's cheap route).

    Raises
    ------
    SimulationError
        When a preroll frame cannot be simulated.
    """
    preroll = getattr(settings, "preroll", 0)
    mode = getattr(settings, "initial_velocity", "rest")
    dt = settings.time_step
    if preroll == 0 and mode == "rest" and rig_parameters is not None:
        solver.reset(rig_params=rig_parameters(index), intervention=intervention, note=note)
        return
    u0 = rig_displacement(index)
    if preroll == 0 and mode == "rest":
        solver.reset(u0, intervention=intervention, note=note)
        return
    v0 = rig_velocity(rig_displacement, index, n_frames, dt)
    if preroll == 0:
        solver.reset(u0 - dt * v0, velocity=v0, intervention=intervention, note=note)
        return
    path = preroll_path(u0, v0, dt, preroll)
    solver.reset(path[0])
    for k, u in enumerate(path[1:], start=2):
        try:
            solver.step(u)
        except SimulationError as err:
            raise SimulationError(f"preroll frame {k} of {preroll}: {err}") from None
    # the first real frame's result carries the restart
    solver.note_intervention(intervention, note)
