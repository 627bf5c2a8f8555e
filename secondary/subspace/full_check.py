"""A reduced solve that knows its error: a full-space step from the same state every N
frames, as an indicator, and optionally as a correction.

Every ``every``-th frame (``check.every``) the frame is also solved in the full space
(:class:`secondary.Solver`, Newton) from the reduced state: ``u_n = u_r,n + B z_n``,
``v_n = (u_n - u_n-1) / h``. The indicator is that frame's distance between the two,

    indicator = |B z - u_c,full|_M / |u_c,full|_M,

the one-step error of the reduced solve where it runs (floor, Galerkin step and cubature
together). With ``correct`` the reduced state is then moved to the full answer projected
onto the basis (``z = B^T M u_c,full``; the velocity from the same projection), which
re-synchronises the reduced motion with the physics at the cost of one full frame in
``every``. The basis is not grown, so nothing leaves the subspace, the shared disk cache
is never touched, and a checkpoint of the reduced state (plus the frame counter and the
last rig displacement) resumes bit for bit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..solver import Solver
from .anatomy import projected_coordinates, set_projected_state

__all__ = ["FullCheck", "CheckedFrame"]


@dataclass(frozen=True)
class FullCheck:
    """How often the full space checks the reduced solve, and whether it corrects it.

    Attributes
    ----------
    every : int
        Check every ``every``-th frame (frame counts from the reset; 0: never).
    correct : bool
        Move the reduced state to the projected full answer on checked frames.
    threshold : float or None
        With ``correct``: correct only frames whose indicator is above this (None: all
        checked frames).
    """

    every: int = 10
    correct: bool = False
    threshold: float | None = None

    def __post_init__(self):
        if self.every < 0:
            raise ValueError(f"check every must be 0 (never) or positive, got {self.every}")
        if self.threshold is not None and not self.threshold >= 0:
            raise ValueError(f"check threshold must be non-negative, got {self.threshold}")


@dataclass
class CheckedFrame:
    """A frame of :class:`CheckedReducedSolver`: the reduced frame and, on checked frames,
    the indicator, whether it corrected, and the seconds the full step took."""

    frame: object
    indicator: float | None = None
    corrected: bool = False
    full_seconds: float = 0.0


class CheckedReducedSolver:
    """A :class:`ReducedSolver` with a :class:`FullCheck` (see the module docstring).

    Parameters
    ----------
    reduced : ReducedSolver
        With cluster cubature (its state is moved by a correction).
    check : FullCheck
    """

    def __init__(self, reduced, check: FullCheck):
        self.reduced, self.check = reduced, check
        r = reduced
        self.full = Solver(r.mesh, r.material, r.J, r.settings)
        self._X = r.mesh.X.ravel()
        self.reset()

    def _u_r(self, u_r, rig_params) -> np.ndarray:
        if u_r is not None:
            return np.asarray(u_r, dtype=float).ravel()
        return self.reduced.J @ np.asarray(rig_params, dtype=float).ravel() - self._X

    def reset(self, u_r0=None, rig_params=None, **kw) -> None:
        self.reduced.reset(u_r0=u_r0, rig_params=rig_params, **kw)
        u0 = np.zeros(self.reduced.mesh.n_dofs) if u_r0 is None and rig_params is None \
            else self._u_r(u_r0, rig_params)
        u0 = u0.copy()
        self.frame_index = 0
        self._rig_prev = [(None, u0), (None, u0)]  # the rig of the last two frames
        self._z_prev = np.zeros(self.reduced.subspace.dim)

    def advance(self, u_r=None, rig_params=None) -> CheckedFrame:
        """One frame: the reduced solve, and the full check (and correction) when due."""
        red = self.reduced
        z_n = red.energy.Z.ravel().copy()
        z_before = self._z_prev
        terms_n = red._terms
        frame = red.advance(u_r=u_r, rig_params=rig_params)
        self.frame_index += 1
        out = CheckedFrame(frame)
        every = self.check.every
        rig = (None if rig_params is None else np.array(rig_params, dtype=float),
               None if u_r is None or rig_params is not None else np.array(u_r, dtype=float))
        if every and self.frame_index % every == 0:
            ur = self._u_r(rig[1], rig[0])
            ur_n, ur_nm1 = (self._u_r(a[1], a[0]) for a in self._rig_prev[::-1])
            t0 = time.perf_counter()
            sub = red.subspace
            h = red.settings.time_step
            u_n = ur_n + sub.displacement(z_n)
            u_nm1 = ur_nm1 + sub.displacement(z_before)
            full = self.full
            state = {name: np.zeros(red.mesh.n_dofs) for name in full.STATE_FIELDS
                     if name not in full.SCALAR_FIELDS}
            state.update(u=u_n, v=(u_n - u_nm1) / h, u_c=u_n - ur_n, u_r=ur_n, u_prev=u_nm1,
                         v_prev=np.zeros_like(u_n), u_c_prev=u_nm1 - ur_nm1)
            state.update({name: np.array(0.0) for name in full.SCALAR_FIELDS})
            full.set_state(state)
            res = full.step(ur)
            u_full = res.u_c
            z_full = projected_coordinates(red, u_full)
            Mu = red.M @ u_full
            nf = float(np.sqrt(max(u_full @ Mu, 0.0)))
            d = sub.displacement(frame.z) - u_full
            nd = float(np.sqrt(max(d @ (red.M @ d), 0.0)))
            out.indicator = nd / nf if nf > 0 else 0.0
            thr = self.check.threshold
            if self.check.correct and (thr is None or out.indicator > thr):
                set_projected_state(red, z_n, z_full, terms_n, red._terms, h)
                out.corrected = True
                frame.z = z_full.copy()
            out.full_seconds = time.perf_counter() - t0
        self._z_prev = z_n
        self._rig_prev = [self._rig_prev[1], rig]
        return out

    # ------------------------------------------------------------------ checkpoints

    def get_state(self) -> dict:
        """The reduced solver's state, plus the frame counter, the last reduced
        coordinates and the rig of the last two frames (a checked frame restarts the full
        step from them)."""
        state = self.reduced.get_state()
        state["check_frame"] = np.array(float(self.frame_index))
        state["check_z_prev"] = self._z_prev.copy()
        for i, (p, u) in enumerate(self._rig_prev):
            if p is not None:
                state[f"check_rig_params_{i}"] = p.copy()
            else:
                state[f"check_rig_u_{i}"] = u.copy()
        return state

    def set_state(self, state: dict) -> None:
        """Continue from a state of :meth:`get_state`."""
        self.reduced.set_state({k: v for k, v in state.items() if not k.startswith("check_")})
        self.frame_index = int(np.asarray(state["check_frame"]))
        self._z_prev = np.array(state["check_z_prev"], dtype=float)
        rig = []
        for i in range(2):
            if f"check_rig_params_{i}" in state:
                rig.append((np.array(state[f"check_rig_params_{i}"], dtype=float), None))
            else:
                rig.append((None, np.array(state[f"check_rig_u_{i}"], dtype=float)))
        self._rig_prev = rig
