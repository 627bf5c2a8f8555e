"""Newton's stopping test bounds the error whatever the convergence rate, and the
iteration cap does not change the physics.

Scene: the neo-Hookean bar (E = 20 kPa, nu = 0.45, strain from the rest shape) whose
middle handle mirrors itself along x over four frames, inverting the middle third;
Newton with the per-element PSD projection at every iteration (``projection="always"``)
converges only linearly there, with step ratios of 0.9 to 0.99.
"""

import numpy as np

from secondary import materials as mat
from secondary.newton import NewtonSettings, _hopeless, newton
from secondary.solver import Solver, SolverSettings
from pipeline.demo.bars import Bar, affine

NH = mat.StableNeoHookean.from_lame(*mat.lame(2e4, 0.45))


def _mirror(bar, f):
    s = 1.0 - 1.6 * min(f / 4.0, 1.0)
    mid = affine(np.diag([s, 1.0, 1.0]), (1.5 * (1.0 - s), 0.3 * np.sin(f), 0.0))
    return bar.rig(affine(), mid, affine())


def _bar():
    return Bar(cells=(9, 2, 2), handles=3, width=0.5)


def test_a_linearly_converging_solve_stops_within_its_tolerance_of_the_minimiser():
    """Pass: for each of frames 1 to 5, the iterate Newton reports converged at tolerance
    1e-6 (projected Hessians, linear convergence) is within 1e-6 of the body's size
    (max norm) of the true minimiser of the same step (a solve to 1e-11 with exact
    Hessians). Measured: at most 0.88 of the tolerance; the former test (the step alone)
    stopped 4 times the tolerance away at frame 4 and hit the 50-iteration cap at
    frames 2 and 3 (24 and 191 times away)."""
    bar = _bar()
    tight = NewtonSettings(tolerance=1e-11, max_iterations=5000, inversion_aware=True,
                           reuse_factorization=False)
    linear = NewtonSettings(tolerance=1e-6, inversion_aware=True, projection="always")
    s = Solver(bar.mesh, NH, bar.J, SolverSettings(time_step=1 / 24, newton=tight))
    for f in range(6):
        u_r = _mirror(bar, f)
        if f >= 1:
            h = s.settings.time_step
            s.potential.begin_step(h, u_r, s.u + h * s.v, s.u_c)
            s.kkt.ready = False
            ref = newton(s.potential, s.u_c, s.kkt, s.size, tight)
            s.kkt.ready = False
            got = newton(s.potential, s.u_c, s.kkt, s.size, linear)
            assert ref.converged and got.converged, f
            assert got.projected > 0
            assert np.abs(got.x - ref.x).max() <= 1e-6 * s.size, f
        s.step(u_r)


def test_the_default_cap_lets_a_slow_frame_converge_without_substeps():
    """Pass: with the default cap (200) every frame of the mirrored bar converges in one
    substep (no intervention); with a cap of 50 set by the user, some frame is retried
    with substeps (the user's cap stays the cap)."""
    bar = _bar()
    for cap, retried in ((None, False), (50, True)):
        kw = {} if cap is None else {"max_iterations": cap}
        s = Solver(bar.mesh, NH, bar.J, SolverSettings(time_step=1 / 24, newton=NewtonSettings(
            inversion_aware=True, projection="always", **kw)))
        res = [s.step(_mirror(bar, f)) for f in range(6)]
        assert all(r.converged for r in res)
        assert any("substeps" in r.interventions for r in res) == retried, cap


def test_a_solve_that_cannot_reach_the_tolerance_stops_early():
    """Pass: past 50 iterations a solve whose steps shrink by 0.999 an iteration (it would
    need thousands more) is given up, one that shrinks by 0.8 is not; before 50 nothing
    is given up."""
    settings = NewtonSettings(tolerance=1e-6)
    slow = list(1e-3 * 0.999 ** np.arange(60))
    fast = list(1e-3 * 0.8 ** np.arange(60))
    assert _hopeless(slow, settings, 59)
    assert not _hopeless(fast, settings, 59)
    assert not _hopeless(slow[:40], settings, 39)
    stalled = [1e-3] * 60
    assert _hopeless(stalled, settings, 59)
