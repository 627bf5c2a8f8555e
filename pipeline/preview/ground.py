"""The ground a preview stands on: a plane through the lowest point of the whole
animation along the stage's up axis, with a grid and a soft shadow under each frame.

The grid's spacing is a power of ten metres, about a quarter of the animation's size, in
stage units through ``metersPerUnit`` (`grid_spacing`). Per frame, the shadow lies under
the frame's points and fades as they leave the ground, and the ground is brightest under
the camera's target (`ShotGround.under`, a `pipeline.preview.raster.Ground`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import up_vector

__all__ = ["grid_spacing", "ShotGround"]


def grid_spacing(size_units: float, mpu: float) -> float:
    """Grid spacing (stage units): a power of ten metres, about a quarter of the size
    `size_units` (stage units); `mpu` is the stage's metersPerUnit."""
    m = max(size_units * mpu, 1e-9) / 4.0
    return 10.0 ** math.floor(math.log10(m)) / mpu


@dataclass(frozen=True)
class ShotGround:
    """The ground of a whole shot (stage units).

    Attributes
    ----------
    up : (3,) float
        The stage's up direction.
    height : float
        The plane's height along `up`: the lowest point of the animation.
    cell : float
        Grid spacing (`grid_spacing`).
    fade : float
        Distance from the camera's target over which the ground fades out.
    """

    up: np.ndarray
    height: float
    cell: float
    fade: float

    @classmethod
    def of(cls, bounds, up_axis: str, mpu: float) -> ShotGround:
        """The ground under every frame of `bounds` (`pipeline.preview.camera.Bounds`)."""
        up = up_vector(up_axis)
        height = float(bounds.frame_lo[:, int(np.argmax(up))].min())
        return cls(up, height, grid_spacing(bounds.size, mpu), 1.2 * bounds.size)

    def under(self, P: np.ndarray, camera):
        """The `Ground` under one frame's points P (n, 3) seen by `camera`: the shadow
        under P, weaker the higher P is, and the ground brightest under the target."""
        from .raster import Ground

        up, height = self.up, self.height
        lo, hi = P.min(axis=0), P.max(axis=0)
        centre = 0.5 * (lo + hi)
        k = int(np.argmax(np.abs(up)))
        flat = np.delete(hi - lo, k)
        radius = max(0.5 * float(np.linalg.norm(flat)) * 0.8, 1e-9)
        lift = float(lo[k] - height)
        strength = 0.6 * float(np.clip(1.0 - lift / (2.5 * radius), 0.0, 1.0))
        shadow = centre.copy()
        shadow[k] = height
        point = np.zeros(3)
        point[k] = height
        spot = np.array(camera.target, dtype=np.float64)
        spot[k] = height
        return Ground(point=tuple(point), normal=tuple(up), cell=self.cell,
                      shadow_centre=tuple(shadow), shadow_radius=radius,
                      shadow_strength=strength, fade_centre=tuple(spot), fade_radius=self.fade)
