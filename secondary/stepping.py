"""The one interface of a frame solver: what the pipeline asks of every solver.

:class:`FrameSolver` is what a shot runner drives, one frame at a time:
:class:`secondary.Solver` (the full space) and
:class:`secondary.subspace.ReducedSolver` (a modal subspace) both satisfy it, and a
solver that adds physics of its own (contact, say) satisfies it too by carrying its extra
state in :meth:`FrameSolver.get_state`.

The rig is given either way, and both solvers take both:

* ``u_r`` (3n,): the rig's displacement of the sim vertices (m);
* ``rig_params`` (p,): the rig's parameters ``p`` with ``X + u_r = J p`` (the flattened
  3x4 affine transforms of the handles or joints for linear blend skinning). A reduced
  solver never needs a 3n-sized vector from them.

Call every method with keywords past its first argument: the two solvers take the same
names, not always in the same order.

State: :meth:`get_state` returns ``{name: numpy array}``, everything the next frame
depends on and nothing else (no factorisation), copied; a checkpoint stores the arrays
under their names whatever they are, and :meth:`set_state` on a solver built the same
way continues bit for bit (after :meth:`drop_factorization` at the same frame in the run
that saved it). A solver may add names (contact: its barrier stiffness) but never
depend on anything outside the dict.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["FrameSolver", "StepResult", "rig_displacement_of"]


@dataclass
class StepResult:
    """What one frame did.

    Attributes
    ----------
    u_c : (N,) float
        Secondary displacement of the sim vertices at the end of the frame (m).
    iterations : int
        Newton iterations, summed over substeps (and over retried attempts).
    converged : bool
    substeps : int
        Substeps the accepted attempt used.
    constraint_residual : float
        ``|C u_c| / (|C| |u_c|)``, 0 where ``u_c`` is 0.
    secondary_displacement : float
        ``max_i |u_c,i|`` over the body's bounding-box diagonal.
    inverted : int
        Elements with ``det F <= 0`` at the end of the frame.
    max_energy_change : float
        The largest energy change of an accepted Newton step (<= 0).
    factorizations : int
        Hessians factorised (Newton iterations that reused one are cheaper).
    flattened : int
        Elements the rig flattens, which carry no elastic energy in the frame (with
        ``rest_shape="rig"``: there is no shape to measure their strain from).
    seconds : float
        Wall time of the frame.
    warnings : list of str
    interventions : list of str
        What the solver did to get the frame through, in order: ``"rig_cut"`` (the
        secondary motion restarted), ``"substeps"`` (retried with more),
        ``"unconverged"`` (the last iterate kept), or the name given to
        :meth:`Solver.reset` (``intervention=``) since the frame before. Each also has a
        warning.
    contact : dict or None
        The contact term's figures for the frame
        (:meth:`secondary.contact.ContactPotential.frame_stats`); None without contact.
    """

    u_c: np.ndarray
    iterations: int
    converged: bool
    substeps: int
    constraint_residual: float
    secondary_displacement: float
    inverted: int
    max_energy_change: float
    seconds: float
    factorizations: int = 0
    flattened: int = 0
    warnings: list = field(default_factory=list)
    interventions: list = field(default_factory=list)
    contact: dict | None = None


@runtime_checkable
class FrameSolver(Protocol):
    """One body, stepped one frame at a time (see the module docstring)."""

    #: the orthonormalised constraint actually enforced (its rows kept and dropped are
    #: reported): a :class:`secondary.constraint.OrthonormalConstraint`
    constraint: object

    @property
    def backend(self) -> str:
        """The linear solver in use (for the report)."""

    def reset(self, u_r0=None, *, rig_params=None, velocity=None, intervention=None,
              note=None) -> None:
        """Start afresh on the rig pose (``u_r0`` or ``rig_params``), with no secondary
        displacement, moving at ``velocity`` (3n,) m/s or at rest; ``intervention`` and
        ``note`` are reported with the next frame."""

    def note_intervention(self, intervention, note=None) -> None:
        """Report ``intervention`` (a name) and ``note`` (a warning) with the next frame."""

    def rig_jump(self, u_r) -> float:
        """How far the rig moves a sim vertex since the last frame, in body sizes."""

    def step(self, u_r=None, rig_params=None):
        """Simulate one frame to the rig pose; a :class:`StepResult`."""

    def get_state(self) -> dict:
        """Everything the next frame depends on, ``{name: array}`` (copies)."""

    def set_state(self, state: dict) -> None:
        """Continue from a state of :meth:`get_state` (raises ValueError if it does not fit)."""

    def drop_factorization(self) -> None:
        """Forget any reused factorisation (a deterministic point for checkpoints)."""


def rig_displacement_of(J, X, u_r=None, rig_params=None) -> np.ndarray:
    """The rig displacement (3n,) from ``u_r`` itself or from ``rig_params`` (``J p - X``).

    Raises
    ------
    ValueError
        Neither or both given, or ``rig_params`` of the wrong length.
    """
    if (u_r is None) == (rig_params is None):
        raise ValueError("give the rig as u_r or as rig_params, exactly one")
    if u_r is not None:
        return np.asarray(u_r, dtype=float).ravel()
    p = np.asarray(rig_params, dtype=float).ravel()
    if p.shape != (J.shape[1],):
        raise ValueError(f"rig_params has {p.size} values, the rig Jacobian {J.shape[1]} "
                         "columns")
    return J @ p - np.asarray(X, dtype=float).ravel()
