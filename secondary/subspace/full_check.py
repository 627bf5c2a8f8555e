"""A reduced solve that knows its error: a full-space step from the same state every N
frames, as an indicator, and optionally as a correction.

Every ``every``-th frame (:class:`FullCheck`) the frame is also solved in the full space
(:class:`secondary.Solver`, Newton) from the reduced state: ``u_n = u_r,n + B z_n``,
``v_n = (u_n - u_n-1) / h``. The indicator is that frame's distance between the two,

    indicator = |B z - u_c,full|_M / |u_c,full|_M,

the one-step error of the reduced solve where it runs (floor, Galerkin step and cubature
together). With ``correct`` the reduced state is then moved to the full answer projected
onto the basis (``z = B^T M u_c,full``; the velocity from the same projection), which
re-synchronises the reduced motion with the physics at the cost of one full frame in
``every``. The basis is not grown, so nothing leaves the subspace, the shared disk cache
is never touched, and a checkpoint of the reduced state (plus the frame counter, the last
reduced coordinates and the rig of the last two frames) resumes bit for bit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..solver import Solver
from .anatomy import projected_coordinates, set_projected_state
from .reduced_energy import ClusteredEnergy
from .reduced_solver import ReducedSettings, ReducedSolver

__all__ = ["FullCheck", "CheckedReducedSolver"]


@dataclass(frozen=True)
class FullCheck:
    """How often the full space checks the reduced solve, and whether it corrects it.

    Attributes
    ----------
    every : int
        Check every ``every``-th frame (frames counted from the reset; 0: never).
    correct : bool
        Move the reduced state to the projected full answer on checked frames.
    threshold : float or None
        With ``correct``: correct only frames whose indicator is above this (None: every
        checked frame).
    """

    every: int = 10
    correct: bool = False
    threshold: float | None = None

    def __post_init__(self):
        if self.every < 0:
            raise ValueError(f"check every must be 0 (never) or positive, got {self.every}")
        if self.threshold is not None and not self.threshold >= 0:
            raise ValueError(f"check threshold must be non-negative, got {self.threshold}")

    def as_dict(self) -> dict:
        return {"every": self.every, "correct": self.correct, "threshold": self.threshold}


class CheckedReducedSolver(ReducedSolver):
    """A :class:`ReducedSolver` (cluster cubature) with a :class:`FullCheck`; the same
    interface, its frames carrying ``indicator``, ``corrected`` and ``full_seconds``.

    Parameters
    ----------
    mesh, material, J, settings, subspace, reduced
        As for :class:`ReducedSolver`.
    check : FullCheck
    """

    def __init__(self, mesh, material, J, settings, subspace,
                 reduced: ReducedSettings = ReducedSettings(), check: FullCheck = FullCheck()):
        self.check = check
        self.full = Solver(mesh, material, J, settings)
        super().__init__(mesh, material, J, settings, subspace, reduced)
        if not isinstance(self.energy, ClusteredEnergy):
            raise ValueError("the full-space check needs cluster cubature")

    def _u_r(self, u_r, rig_params) -> np.ndarray:
        if u_r is not None:
            return np.asarray(u_r, dtype=float).ravel()
        return self.J @ np.asarray(rig_params, dtype=float).ravel() - self._X

    def reset(self, u_r0=None, rig_params=None, **kw) -> None:
        super().reset(u_r0=u_r0, rig_params=rig_params, **kw)
        rig = (None if rig_params is None else np.array(rig_params, dtype=float).ravel(),
               None if u_r0 is None or rig_params is not None
               else np.array(u_r0, dtype=float).ravel())
        if rig[0] is None and rig[1] is None:
            rig = (None, np.zeros(self.mesh.n_dofs))
        self.frame_index = 0
        self._rig_prev = [rig, rig]  # the rig of the last two frames
        self._z_prev = np.zeros(self.subspace.dim)

    def advance(self, u_r=None, rig_params=None):
        """One frame: the reduced solve, and the full check (and correction) when due."""
        t0 = time.perf_counter()
        z_n = self.energy.Z.ravel().copy()
        terms_n = self._terms
        frame = super().advance(u_r=u_r, rig_params=rig_params)
        self.frame_index += 1
        rig = (None if rig_params is None else np.array(rig_params, dtype=float).ravel(),
               None if u_r is None or rig_params is not None
               else np.array(u_r, dtype=float).ravel())
        every = self.check.every
        if every and self.frame_index % every == 0:
            t1 = time.perf_counter()
            ur = self._u_r(rig[1], rig[0])
            ur_n, ur_nm1 = (self._u_r(a[1], a[0]) for a in self._rig_prev[::-1])
            h = self.settings.time_step
            u_n = ur_n + self.subspace.displacement(z_n)
            u_nm1 = ur_nm1 + self.subspace.displacement(self._z_prev)
            N = self.mesh.n_dofs
            state = {name: np.zeros(N) for name in self.full.STATE_FIELDS
                     if name not in self.full.SCALAR_FIELDS}
            state.update(u=u_n, v=(u_n - u_nm1) / h, u_c=u_n - ur_n, u_r=ur_n, u_prev=u_nm1,
                         u_c_prev=u_nm1 - ur_nm1)
            state.update({name: np.array(0.0) for name in self.full.SCALAR_FIELDS})
            self.full.set_state(state)
            u_full = self.full.step(ur).u_c
            nf = float(np.sqrt(max(u_full @ (self.M @ u_full), 0.0)))
            d = self.subspace.displacement(frame.z) - u_full
            nd = float(np.sqrt(max(d @ (self.M @ d), 0.0)))
            frame.indicator = nd / nf if nf > 0 else 0.0
            thr = self.check.threshold
            if self.check.correct and (thr is None or frame.indicator > thr):
                z_full = projected_coordinates(self, u_full)
                set_projected_state(self, z_n, z_full, terms_n, self._terms, h)
                frame.corrected = True
                frame.z = z_full.copy()
            frame.full_seconds = time.perf_counter() - t1
            frame.seconds = time.perf_counter() - t0
        self._z_prev = z_n
        self._rig_prev = [self._rig_prev[1], rig]
        return frame

    def describe(self) -> dict:
        return super().describe() | {"full_check": self.check.as_dict()}

    # ------------------------------------------------------------------ checkpoints

    def get_state(self) -> dict:
        """The reduced solver's state, plus the frame counter, the last reduced
        coordinates and the rig of the last two frames (a checked frame restarts the full
        step from them)."""
        state = super().get_state()
        state["check_frame"] = np.array(float(self.frame_index))
        state["check_z_prev"] = self._z_prev.copy()
        for i, (p, u) in enumerate(self._rig_prev):
            state[f"check_rig_{i}"] = (p if p is not None else u).copy()
            state[f"check_rig_is_params_{i}"] = np.array(float(p is not None))
        return state

    def set_state(self, state: dict) -> None:
        """Continue from a state of :meth:`get_state`."""
        super().set_state(state)  # checks every field of get_state, these too
        try:
            self.frame_index = int(np.asarray(state["check_frame"]))
            self._z_prev = np.array(state["check_z_prev"], dtype=float)
            rig = []
            for i in range(2):
                a = np.array(state[f"check_rig_{i}"], dtype=float)
                rig.append((a, None) if float(np.asarray(state[f"check_rig_is_params_{i}"]))
                           else (None, a))
        except KeyError as err:
            raise ValueError(f"reduced solver state: missing {err.args[0]!r}") from None
        self._rig_prev = rig
