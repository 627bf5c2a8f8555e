"""A character already moving at the first frame: no pop with ``initial_velocity: rig`` or
a ``preroll``.

Scene: the thick bar (momentum leaking on, so that the rig's momentum reaches the
surface) travelling at 2 m/s along x from before the first frame. The exact motion has
no secondary displacement at all (a steady translation); starting from rest, the body
jolts.
"""

import numpy as np
import pytest

from pipeline.shot.initial_state import ShotSolverSettings, preroll_path, start
from secondary.solver import Solver
from pipeline.demo.bars import Bar, affine, material

SPEED = 2.0  # m/s
FRAMES = 24


def _moving(bar, i, fps=24):
    t = np.array([SPEED * i / fps, 0.0, 0.0])
    return bar.rig(affine(t=t), affine(t=t))


def _pop(**start_settings):
    """Largest secondary displacement (fraction of the size) over the first 24 frames."""
    bar = Bar(cells=(6, 2, 2), length=3.0, width=0.6)
    settings = ShotSolverSettings(time_step=1 / 24, momentum_leaking=True, rest_shape="rig",
                                  **start_settings)
    s = Solver(bar.mesh, material("arap", 1e5, 0.4), bar.J, settings)
    rig = lambda i: _moving(bar, i)  # noqa: E731
    start(s, settings, rig, 0, FRAMES)
    res = [s.step(rig(i)) for i in range(FRAMES)]
    assert all(r.converged and not r.interventions for r in res)
    return max(r.secondary_displacement for r in res)


def test_the_rigs_velocity_or_a_preroll_removes_the_first_frame_pop():
    """Pass: starting at rest the bar jolts (its surface lags by more than 1e-3 of its
    size: measured 3.3e-2); started with the rig's velocity it does not move at all
    (below 1e-12); after a preroll of 24 frames, below 5% of the jolt (measured 2.7%)."""
    rest = _pop()
    assert rest > 1e-3
    assert _pop(initial_velocity="rig") < 1e-12
    assert _pop(preroll=24) < 0.05 * rest


def test_the_preroll_eases_in_from_rest():
    """Pass: the preroll's rig starts at rest (its first step is below 1% of the first
    frame's), reaches the first frame's velocity at its end (within 2%), and moves
    monotonically along the velocity's direction."""
    u0, v0, dt = np.zeros(3), np.array([2.0, 0.0, 0.0]), 1 / 24
    path = np.array(preroll_path(u0, v0, dt, 24) + [u0])
    steps = np.diff(path[:, 0])
    assert steps[0] < 1e-2 * v0[0] * dt
    assert steps[-1] == pytest.approx(v0[0] * dt, rel=0.02)
    assert np.all(steps > 0)


def test_start_settings_are_validated():
    with pytest.raises(ValueError, match="initial_velocity"):
        ShotSolverSettings(time_step=1 / 24, initial_velocity="fast")
    with pytest.raises(ValueError, match="preroll"):
        ShotSolverSettings(time_step=1 / 24, preroll=-1)
