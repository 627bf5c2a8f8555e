"""Small generated scenes: bars driven by affine handles (the stability tests and benchmarks).

Every scene is a few hundred tets at most, so that a case runs in well under a second a
frame. Lengths in metres, moduli in Pa, times in seconds.
"""

from __future__ import annotations

import numpy as np

from rigs import lbs_jacobian
from secondary import materials as mat
from secondary.tetmesh import TetMesh
from secondary.mesh.box import box_tets

#: the materials every model-parametrised case runs, at the stiffness of soft flesh
MODELS = {
    "arap": lambda E, nu: mat.ARAP(k=2.0 * mat.lame(E, nu)[0]),
    "corotated": lambda E, nu: mat.FixedCorotated(*mat.lame(E, nu)),
    "neohookean": lambda E, nu: mat.StableNeoHookean.from_lame(*mat.lame(E, nu)),
}


def material(model: str, E: float = 1e5, nu: float = 0.4):
    return MODELS[model](E, nu)


def affine(R=None, t=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(3, 4) affine handle transform ``[R | t]``."""
    R = np.eye(3) if R is None else np.asarray(R, float)
    return np.hstack([R, np.asarray(t, float)[:, None]])


def rotation(axis, angle: float) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


class Bar:
    """A bar along x, ``length`` by ``width`` by ``width``, with handles whose weights are
    piecewise linear along x.

    Parameters
    ----------
    cells : (3,) int
        Cubes along x, y, z (six tets each).
    handles : int
        2: the two ends (weights ramp over the whole length). 3: the two thirds at the
        ends and a middle handle that owns the middle third alone (so that a middle
        handle scaled to zero collapses whole elements).
    scale : float
        Every length times this (metres).
    """

    def __init__(self, cells=(6, 1, 1), handles: int = 2, length: float = 3.0,
                 width: float = 0.5, scale: float = 1.0):
        L, w = length * scale, width * scale
        X, T = box_tets(*cells, size=(L, w, w), origin=(0.0, -w / 2, -w / 2))
        s = X[:, 0] / L
        if handles == 2:
            W = np.column_stack([1.0 - s, s])
        else:
            w0 = np.clip(1.0 - 3.0 * s, 0, 1)
            w2 = np.clip(3.0 * s - 2.0, 0, 1)
            W = np.column_stack([w0, 1.0 - w0 - w2, w2])
        self.mesh = TetMesh(X, T)
        self.W = W
        self.J = lbs_jacobian(X, W)
        self.X0 = X.ravel()
        self.scale = scale
        self.length = L

    @property
    def size(self) -> float:
        return self.mesh.diameter

    def rig(self, *transforms) -> np.ndarray:
        """The rig displacement (3n,) of the sim vertices for one (3, 4) transform per
        handle."""
        return self.J @ np.stack(transforms).reshape(-1) - self.X0


def jerk_and_stop(bar: Bar, t: float, height: float = 0.5, stop: float = 0.25) -> np.ndarray:
    """Handle 1 (the far end) rises by ``height`` (times the bar's scale) along a smooth
    ramp that ends at ``stop`` seconds; handle 0 stays."""
    y = height * bar.scale * np.sin(0.5 * np.pi * min(t, stop) / stop) ** 2
    return bar.rig(affine(), affine(t=(0.0, y, 0.0)))


def wave(bar: Bar, frame: int, amplitude: float = 0.6) -> np.ndarray:
    """Handle 1 jerks up over six frames and stops; handle 0 stays put."""
    s = min(frame / 6.0, 1.0)
    return bar.rig(affine(), affine(t=(0.0, amplitude * bar.scale * s, 0.0)))


def excess_energy(solver, static_elastic: float) -> float:
    """Kinetic plus elastic energy of the body (J) above the static state's elastic
    energy ``static_elastic``: the energy of the jiggle when the rig is at rest."""
    v = solver.v
    return float(0.5 * v @ (solver.M @ v) + solver.elastic.energy(solver.mesh.X.ravel() + solver.u)
                 - static_elastic)
