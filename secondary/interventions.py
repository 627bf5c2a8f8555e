"""What the solver does to get a frame through, and how it says so.

Each intervention has a name, listed per frame in :attr:`secondary.StepResult.interventions`
(and in the report's ``interventions``), and a warning:

- ``"rig_cut"``: the rig jumped by more than ``rig_cut`` body sizes in one frame; the
  secondary motion restarts there;
- ``"substeps"``: the frame failed and was retried with twice the substeps;
- ``"unconverged"``: at ``max_substeps`` it still did not converge; its last iterate is
  kept.
"""

from __future__ import annotations

__all__ = ["INTERVENTIONS", "rig_cut_note", "describe_failure"]

#: the names an intervention may have
INTERVENTIONS = ("rig_cut", "substeps", "unconverged")

_FAILURES = {
    "max_iterations": "Newton did not converge within the iteration cap (or its rate "
                      "showed that it would not)",
    "line_search": "the line search could not lower the energy",
    "not_positive_definite": "the Hessian was not positive definite",
    "not_finite": "the solve produced NaN or infinite values",
    "blow_up": "the secondary motion blew up (larger than the rig's shape in a solve that "
               "did not converge, or far larger in any)",
}


def rig_cut_note(jump: float, cut: float, how: str = "at rest on the rig") -> str:
    """The warning of a restart after a rig cut of ``jump`` body sizes (``how``: "at
    rest on the rig", "moving with the rig", ...)."""
    return (f"the rig jumped {jump:.3g} body sizes in one frame (more than rig_cut = "
            f"{cut:g}: a cut or a teleport): the secondary motion restarts here, {how}")


def describe_failure(reason: str) -> str:
    """A failed solve's reason (:attr:`secondary.newton.NewtonResult.reason`, or
    ``"blow_up"``) in words."""
    return _FAILURES.get(reason, reason)
