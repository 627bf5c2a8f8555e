"""The anatomy of a reduced solve's error: its parts measured apart, against a reference.

Given the converged full-space solve of a shot (``u_c`` per frame) and a reduced solver
of the same character, on the render vertices (or sim vertices when no map is given):

- ``floor``: the reference projected M-orthogonally onto the basis every frame
  (``z = B^T M u_c``, ``B`` being M-orthonormal), what no reduced dynamics can beat;
- ``one_step``: every frame, the reduced state set to the projected reference (this
  frame and the last, for the velocity) and advanced one frame, against the reference's
  next frame (the full solver restarted the same way gives ~0);
- ``amplitude``: time-averaged RMS of the reduced motion over the reference's;
- ``lag``: the shift (frames, positive: the reduced motion lags) that best aligns the
  two, and the error once aligned;
- ``self_shift``: the reference against itself shifted by one frame, a scale for
  reading any of these numbers.

Each error is ``sqrt(sum_f |a_f - ref_f|^2 / sum_f |ref_f|^2)``, the measure of
``secondary bench``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["anatomy", "projected_coordinates", "set_projected_state", "relative_error",
           "amplitude_ratio", "best_lag", "one_step_render", "LAG_WINDOW"]

#: shifts tried by :func:`best_lag`, in frames either way
LAG_WINDOW = 3


def relative_error(a: np.ndarray, ref: np.ndarray) -> float:
    """``sqrt(sum |a - ref|^2 / sum |ref|^2)`` over all frames and vertices."""
    d2 = float(np.sum((np.asarray(a, float) - ref) ** 2))
    r2 = float(np.sum(np.asarray(ref, float) ** 2))
    return float(np.sqrt(d2 / r2)) if r2 > 0 else (0.0 if d2 == 0 else float("inf"))


def amplitude_ratio(a: np.ndarray, ref: np.ndarray) -> float:
    """Time-averaged RMS of ``a`` over that of ``ref`` (F, r, 3)."""
    r2 = float(np.sum(np.asarray(ref, float) ** 2))
    return float(np.sqrt(float(np.sum(np.asarray(a, float) ** 2)) / r2)) if r2 > 0 else 0.0


def best_lag(a: np.ndarray, ref: np.ndarray, window: int = LAG_WINDOW) -> tuple:
    """(shift, error) of the shift ``s`` in ``-window .. window`` minimising the error of
    ``a[f + s]`` against ``ref[f]`` over the frames both have (``s > 0``: ``a`` lags)."""
    F = len(ref)
    best = (0, relative_error(a, ref))
    for s in range(-window, window + 1):
        if s == 0 or abs(s) >= F:
            continue
        if s > 0:
            e = relative_error(a[s:], ref[:F - s])
        else:
            e = relative_error(a[:F + s], ref[-s:])
        if e < best[1]:
            best = (s, e)
    return best


def projected_coordinates(solver, u_c: np.ndarray) -> np.ndarray:
    """(d,) ``z = B^T M u_c``: the M-orthogonal projection of ``u_c`` (3n,) onto the
    solver's basis (``B^T M B = I``)."""
    sub = solver.subspace
    Mu = solver.M @ np.asarray(u_c, dtype=float).ravel()
    if sub.kron:
        return (sub.Y.T @ Mu.reshape(-1, 3)).ravel()
    return sub.B.T @ Mu


def set_projected_state(solver, z_prev: np.ndarray, z: np.ndarray, terms_prev, terms,
                        h: float) -> None:
    """Put ``solver`` (a :class:`ReducedSolver` with cluster cubature) at the reduced
    state ``z`` after ``z_prev``, the rig's terms of those frames ``terms_prev`` and
    ``terms`` (as ``solver._rig`` gives them), the velocity over the step ``h``."""
    E = solver.energy
    Z, Zp = np.reshape(z, (-1, 3)), np.reshape(z_prev, (-1, 3))
    bu = terms[0] - E.YtMX + Z
    bu_prev = terms_prev[0] - E.YtMX + Zp
    state = list(E.state())
    state[0], state[1], state[2], state[3] = Z.copy(), Zp.copy(), bu, (bu - bu_prev) / h
    E.restore(state)
    solver._terms = terms
    if hasattr(E, "after_restore"):
        E.after_restore()


def one_step_render(solver, rig_args: list, z_ref: np.ndarray, render) -> np.ndarray:
    """(F, r, 3) render displacements of one reduced frame from the projected reference:
    frame ``f`` (``f >= 2``) advanced from the projections of frames ``f - 2`` and
    ``f - 1``; frames 0 and 1 from the reduced solve started at rest (as the reference).

    ``rig_args[f]``: the keyword arguments of ``solver.advance`` for frame ``f``;
    ``z_ref`` (F, d) the projected reference; ``render(z)`` the map to the output.
    """
    F = len(rig_args)
    h = solver.settings.time_step  # the frame's velocity (exact with one substep)
    terms = [solver._rig(a.get("u_r"), a.get("rig_params")) for a in rig_args]
    out = []
    solver.reset(**{("u_r0" if k == "u_r" else k): v for k, v in rig_args[0].items()})
    for f in range(F):
        if f >= 2:
            set_projected_state(solver, z_ref[f - 2], z_ref[f - 1], terms[f - 2],
                                terms[f - 1], h)
        fr = solver.advance(**rig_args[f])
        out.append(render(fr.z))
    return np.array(out, dtype=float)


def anatomy(solver, rig_args: list, u_ref: np.ndarray, render, reduced_render=None,
            E=None) -> dict:
    """The anatomy columns of a reduced solver against a reference.

    Parameters
    ----------
    solver : ReducedSolver
        With cluster cubature (it is reset and stepped; its state afterwards is the one
        of the one-step pass).
    rig_args : list of dict
        Per frame, the keyword arguments of ``solver.advance`` (``rig_params`` or ``u_r``).
    u_ref : (F, n, 3) float
        The reference's secondary displacement of the sim vertices.
    render : callable
        ``render(z)`` -> (r, 3), the reduced coordinates on the output vertices.
    reduced_render : (F, r, 3) float, optional
        The reduced solve's own output over the shot (for amplitude and lag); None: run
        it here.
    E : (r, n) sparse, optional
        The reference onto the output vertices (None: the sim vertices).

    Returns
    -------
    dict with ``floor``, ``one_step``, ``amplitude_ratio``, ``lag_frames`` and
    ``err_aligned`` (see the module docstring).
    """
    F = len(rig_args)
    ref = np.array([u if E is None else E @ u for u in np.asarray(u_ref)], dtype=float)
    ref = ref.reshape(F, -1, 3)
    z_ref = np.array([projected_coordinates(solver, u) for u in np.asarray(u_ref)])
    floor = relative_error(np.array([render(z) for z in z_ref], dtype=float), ref)
    if reduced_render is None:
        first = {("u_r0" if k == "u_r" else k): v for k, v in rig_args[0].items()}
        solver.reset(**first)
        reduced_render = np.array([render(solver.advance(**a).z) for a in rig_args],
                                  dtype=float)
    one = one_step_render(solver, rig_args, z_ref, render)
    lag, aligned = best_lag(reduced_render, ref)
    return {"floor": floor,
            "one_step": relative_error(one[2:], ref[2:]) if F > 2 else 0.0,
            "amplitude_ratio": amplitude_ratio(reduced_render, ref),
            "lag_frames": int(lag), "err_aligned": aligned}
