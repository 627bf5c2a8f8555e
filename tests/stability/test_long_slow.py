"""1000-frame shots: bounded energy, no drift, no NaN (``-m slow``).

Scene: the 3 m bar (strain from the rest shape) whose far handle swings up and down
sinusoidally (0.3 m, period 1 s) for 1000 frames at 24 fps (42 s of animation), with
light mass damping (0.5 1/s, so that the motion settles into the periodic response) and
without damping.
"""

import numpy as np
import pytest

from secondary.solver import Solver, SolverSettings
from pipeline.demo.bars import Bar, affine, material

FRAMES = 1000
FPS = 24


def _swing(bar, f):
    return bar.rig(affine(), affine(t=(0.0, 0.3 * np.sin(2 * np.pi * f / FPS), 0.0)))


@pytest.mark.slow
@pytest.mark.parametrize("integrator,damping", [("backward_euler", 0.5), ("bdf2", 0.5),
                                                ("bdf2", 0.0)])
def test_a_1000_frame_shot_stays_bounded_and_does_not_drift(integrator, damping):
    """Pass: every frame finite and converged with one substep, constraint residual below
    1e-8; the jiggle's energy (kinetic plus elastic) over the last 500 frames never
    exceeds 1.2 times its largest over frames 100 to 500 (bounded, no growth); with
    damping, the mean of u_c over the last second equals that over the 20th second to
    1% of the motion (the periodic response: no drift)."""
    bar = Bar()
    s = Solver(bar.mesh, material("arap", 1e5, 0.4), bar.J, SolverSettings(
        time_step=1 / FPS, integrator=integrator, mass_damping=damping))
    s.reset(_swing(bar, 0))
    energy, u = [], []
    for f in range(FRAMES):
        r = s.step(_swing(bar, f))
        assert np.all(np.isfinite(r.u_c)) and r.converged and r.substeps == 1, f
        assert r.constraint_residual < 1e-8
        energy.append(0.5 * s.v @ (s.M @ s.v) + s.elastic.energy(bar.mesh.X.ravel() + s.u))
        u.append(r.u_c)
    energy, u = np.array(energy), np.array(u)
    assert energy[500:].max() <= 1.2 * energy[100:500].max()
    if damping:
        motion = np.abs(u[500:] - u[500:].mean(axis=0)).max()
        drift = np.abs(u[-FPS:].mean(axis=0) - u[19 * FPS:20 * FPS].mean(axis=0)).max()
        assert drift <= 0.01 * motion
