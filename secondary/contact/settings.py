"""``ContactSettings``: what a body collides with, and the barrier's reach."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ContactSettings", "DEFAULT_DISTANCE_FRACTION"]

#: the default barrier reach ``d_hat``: this fraction of the body's bounding-box diagonal
#: at rest (a 2 m character: 2 mm, well under a render edge and above float32 rounding)
DEFAULT_DISTANCE_FRACTION = 1e-3


@dataclass(frozen=True)
class ContactSettings:
    """Contact of one body.

    Attributes
    ----------
    distance : float
        The barrier's reach ``d_hat`` (metres).
    self_contact : bool
        Distant parts of the body's own surface collide.
    ground_normal : (3,) float or None
        Unit normal of an infinite ground plane (the up axis); None: no ground.
    ground_height : float
        ``normal . y`` of the ground (metres).
    ccd_rescale : float
        A line search's first trial stops at this fraction of the time of impact.
    """

    distance: float
    self_contact: bool = False
    ground_normal: tuple | None = None
    ground_height: float = 0.0
    ccd_rescale: float = 0.8

    def __post_init__(self):
        if not (np.isfinite(self.distance) and self.distance > 0):
            raise ValueError(f"contact distance must be positive, got {self.distance}")
