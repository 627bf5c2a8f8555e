"""``SolverState``: what :class:`secondary.solver.Solver` hands from one frame to the
next, as plain arrays for checkpoints (the contact term's stiffness included)."""

from __future__ import annotations

import numpy as np

__all__ = ["SolverState"]


class SolverState:
    """Checkpoints of a :class:`secondary.solver.Solver` (a mixin: it reads the solver's
    ``mesh``, ``kkt``, ``contact`` and state fields)."""

    # -- checkpoints: the state one frame hands to the next ---------------------------

    #: attributes that carry over from one frame to the next, each an (N,) float array
    #: but ``h_prev``: total displacement ``u`` (m), velocity ``v`` (m/s), secondary
    #: displacement ``u_c`` and rig displacement ``u_r`` (m) at the end of the last frame;
    #: BDF2's previous step ``u_prev``, ``v_prev``, ``u_c_prev`` and its length
    #: ``h_prev`` (s, a 0-d array; 0: none). An integrator that keeps earlier states adds
    #: their names here, so that checkpoints carry them.
    STATE_FIELDS = ("u", "v", "u_c", "u_r", "u_prev", "v_prev", "u_c_prev", "h_prev")
    #: the fields that are scalars (0-d arrays in a state)
    SCALAR_FIELDS = ("h_prev",)

    def get_state(self) -> dict:
        """Everything the next frame depends on, as plain arrays: ``{name: (N,) float}``
        for each of :attr:`STATE_FIELDS` (copies; ``h_prev`` a 0-d array).

        The factorised Hessian is not part of it: after :meth:`set_state` the next
        Newton solve factorises afresh, and a run that is not resumed gets the same
        numbers by calling :meth:`drop_factorization` where it saves a state.
        """
        state = {name: np.array(getattr(self, name), dtype=float, copy=True)
                 for name in self.STATE_FIELDS}
        if self.contact is not None:  # its stiffness and last frame's surfaces
            state.update(self.contact.get_state())
        return state

    def set_state(self, state: dict) -> None:
        """Continue from a state of :meth:`get_state` (of a solver built the same way).

        Drops the factorisation, so the next frame is the same as after
        :meth:`drop_factorization` in the run that saved the state.

        Raises
        ------
        ValueError
            A field is missing, or has the wrong size or non-finite values.
        """
        N = self.mesh.n_dofs
        missing = [k for k in self.STATE_FIELDS if k not in state]
        if missing:
            raise ValueError(f"solver state lacks {', '.join(missing)}")
        arrays = {}
        for name in self.STATE_FIELDS:
            a = np.array(state[name], dtype=float, copy=True).reshape(-1)
            n = 1 if name in self.SCALAR_FIELDS else N
            if a.shape != (n,):
                raise ValueError(f"solver state '{name}' has {a.size} values, expected {n}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"solver state '{name}' has NaN or infinite values")
            arrays[name] = float(a[0]) if name in self.SCALAR_FIELDS else a
        for name, a in arrays.items():
            setattr(self, name, a)
        if self.contact is not None:
            if "contact_kappa" not in state:
                raise ValueError("solver state lacks contact_kappa (saved without contact)")
            self.contact.set_state(state)
        self._pending, self._pending_notes = [], []
        self.drop_factorization()

    def drop_factorization(self) -> None:
        """Forget the factorised Hessian kept for reuse: the next Newton iteration
        factorises afresh (a deterministic point for checkpoints and resumes)."""
        self.kkt.ready = False
        self._factored_h = None
