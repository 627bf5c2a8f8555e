"""What one reduced frame did: :class:`ReducedFrame` (the cheap result of
:meth:`ReducedSolver.advance`) and :class:`ReducedStepResult` (a
:class:`secondary.StepResult` of :meth:`ReducedSolver.step`, plus its reduced solve)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..solver import StepResult

__all__ = ["ReducedFrame", "ReducedStepResult"]


@dataclass
class ReducedFrame:
    """What one frame's reduced solve did (the cheap result of :meth:`ReducedSolver.advance`).

    Attributes
    ----------
    z : (d,) float
        Reduced coordinates of ``u_c`` at the end of the frame.
    iterations : int
        Local-global or Newton iterations, summed over substeps.
    converged : bool
        Every substep reached the tolerance (with a fixed count: no line search failed).
    change : float
        The last iteration's change of ``u_c``, relative to the body's size.
    max_energy_change : float
        Newton: the largest energy change of an accepted step (<= 0); 0 otherwise.
    flattened : int
        Clusters (or tets) the rig flattens, with ``rest_shape="rig"``.
    seconds : float
    failure : str or None
        Why a substep did not converge (the first): ``"max_iterations"`` or
        ``"line_search"`` (Newton could not lower the energy: its last iterate is kept).
    indicator : float or None
        On a frame checked in the full space (:class:`~secondary.subspace.full_check.
        CheckedReducedSolver`): the reduced frame's distance from the full step from the
        same state, relative (M norm); None on other frames.
    corrected : bool
        The check moved the state to the full step's projection.
    full_seconds : float
        Time of the check's full step (included in ``seconds``).
    """

    z: np.ndarray
    iterations: int
    converged: bool
    change: float
    max_energy_change: float
    flattened: int
    seconds: float
    failure: str | None = None
    indicator: float | None = None
    corrected: bool = False
    full_seconds: float = 0.0


class ReducedStepResult(StepResult):
    """A :class:`secondary.StepResult` of a reduced frame, plus its reduced solve.

    ``inverted`` (a pass over every tet, the one O(t) part of a result) is counted when
    first read. Extra attributes: ``z`` (d,), ``change`` (the last iteration's change
    of ``u_c`` over the body's size), ``indicator`` and ``corrected`` (of a full-space
    check, :class:`ReducedFrame`).
    """

    def __init__(self, *, z, change, inverted_count, indicator=None, corrected=False,
                 **fields):
        self.z = z
        self.change = change
        self.indicator = indicator
        self.corrected = corrected
        self._count = inverted_count
        super().__init__(inverted=None, **fields)

    @property
    def inverted(self) -> int:
        if self._inverted is None:
            self._inverted = int(self._count())
        return self._inverted

    @inverted.setter
    def inverted(self, value):
        self._inverted = value
