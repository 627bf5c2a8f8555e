"""The fast path of a character in a subspace: rig parameters in, render displacements out.

A character with a ``subspace`` of skinning eigenmodes is stepped by
:class:`secondary.subspace.fast_frames.FastFrames`: the rig's parameters each frame
(UsdSkel skinning transforms, a reference scene's handles; ``X + u_r = J p``), the
reduced solve, and one composed float32 map from the reduced coordinates to the render
vertices' secondary displacement (mask included). A point cache (no parameters) gives the
solver its displacement ``u_r`` instead, the solver's cheapest exact route for it.

The checkpoint keeps the reduced coordinates of the frames done (``(k, q, 3)``, in the
place of the full path's sim-vertex displacements) and the solver's reduced state; a
resumed run maps the restored frames through the same map, so it writes the same bytes.
"""

from __future__ import annotations

import numpy as np

from secondary.interventions import rig_cut_note
from secondary.solver import SimulationError
from secondary.subspace.fast_frames import FastFrames

from ..errors import NumericalError
from . import initial_state as startup

__all__ = ["uses_fast_path", "simulate_fast"]


def uses_fast_path(solver) -> bool:
    """Whether ``solver`` is stepped by the fast path (a reduced solver of skinning
    eigenmodes)."""
    sub = getattr(solver, "subspace", None)
    return hasattr(solver, "advance") and sub is not None and sub.kron


def simulate_fast(ch, solver, rep, progress=None, checkpoint=None, restored=None,
                  current=None):
    """Step ``solver`` over every frame of ``ch`` (a :class:`SimCharacter`) by the fast
    path, recording each frame in ``rep``.

    ``restored``: the frames of a checkpoint already checked to fit (their ``u_c`` the
    reduced coordinates, ``(k, q, 3)``), the solver set to its state. ``current``: a
    list whose first item is set to each frame's time code as it starts (for the log
    line of a run that SIGTERM stops).

    Returns
    -------
    render : (F, r, 3) float32
        The render vertices' secondary displacement per frame (m, mask applied).
    Z : (F, q, 3) float
        The reduced coordinates per frame.
    """
    fast = FastFrames(solver, ch.embedding, ch.render_size)
    F = len(ch.frames)
    q = solver.subspace.dim // 3
    render = np.empty((F, ch.embedding.shape[0], 3), dtype=np.float32)
    Z = np.empty((F, q, 3))
    start = 0
    if restored is not None:
        start = restored.done
        Z[:start] = restored.u_c
        for i in range(start):
            render[i] = fast.displacement(Z[i].ravel())
        if progress is not None:
            progress(start, F)
    fast.frame_index = start  # inverted elements are counted on the same frames on resume
    params = ch.rig_parameters
    for i in range(start, F):
        t = ch.frames[i]
        if current is not None:
            current[0] = t
        p = None if params is None else params(i)
        u_r = ch.rig_displacement(i) if p is None else None
        try:
            _start_or_restart(solver, fast, ch, i, u_r, p)
            res, D, disp = fast.step(u_r, p, count_inverted=i == F - 1)
        except SimulationError as err:
            raise NumericalError(f"{ch.prim}: frame {t:g}: {err}") from None
        rep.add(t, res, disp)
        render[i] = D
        Z[i] = res.z.reshape(q, 3)
        done = i + 1
        if checkpoint is not None and (checkpoint.due(done) or done == F):
            checkpoint.save(ch.prim, ch.frames[:done], Z[:done], rep.frame_records(),
                            solver.get_state())
        if progress is not None:
            progress(done, F)
    return render, Z


def _start_or_restart(solver, fast: FastFrames, ch, i: int, u_r, p) -> None:
    """Start the solver at the first frame, or restart it after a rig cut (the rig's
    jump read at the sample vertices: :meth:`FastFrames.rig_jump`)."""
    cut = ch.settings.rig_cut
    F = len(ch.frames)
    if i == 0:
        startup.start(solver, ch.settings, ch.rig_displacement, i, F,
                      rig_parameters=ch.rig_parameters)
    elif cut is not None and (jump := fast.rig_jump(u_r, p)) > cut:
        note = rig_cut_note(jump, cut, startup.describe(ch.settings))
        startup.start(solver, ch.settings, ch.rig_displacement, i, F, intervention="rig_cut",
                      note=note, rig_parameters=ch.rig_parameters)
