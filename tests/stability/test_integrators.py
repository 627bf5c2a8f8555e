"""Backward Euler and BDF2: order of convergence in time, energy, substeps by a target
time step, and checkpoints of BDF2's two-step state.

Scene: the 3 m bar of :mod:`pipeline.demo.bars` whose far end is jerked up and
stopped (``jerk_and_stop``), strain from the rest shape (so the bar bends and rings).
"""

import numpy as np
import pytest

from secondary.integrators import step_form
from secondary.newton import NewtonSettings
from secondary.solver import Solver, SolverSettings
from pipeline.demo.bars import Bar, excess_energy, jerk_and_stop, material

TIGHT = NewtonSettings(tolerance=1e-10, reuse_factorization=False)


def _final_u_c(bar, m, integrator, steps, T=0.5):
    s = Solver(bar.mesh, m, bar.J, SolverSettings(time_step=T / steps, integrator=integrator,
                                                  newton=TIGHT))
    s.reset(jerk_and_stop(bar, 0.0))
    for k in range(1, steps + 1):
        res = s.step(jerk_and_stop(bar, k * T / steps))
        assert res.converged
    return res.u_c


def test_bdf2_is_second_order_in_time_and_backward_euler_first():
    """Pass: the change of u_c at t = 0.5 s between 16, 32, 64 and 128 steps (Richardson:
    the ratio of successive changes is 2^order) gives BDF2 orders of at least 1.6, the
    finest at least 1.9, and backward Euler orders of at most 1.1. Measured: BDF2 1.71,
    2.00; backward Euler 0.74, 0.83 (E = 30 kPa ARAP bar, rest shape)."""
    bar, m = Bar(), material("arap", 3e4, 0.4)
    orders = {}
    for integrator in ("bdf2", "backward_euler"):
        u = [_final_u_c(bar, m, integrator, n) for n in (16, 32, 64, 128)]
        d = [np.abs(a - b).max() for a, b in zip(u[:-1], u[1:])]
        orders[integrator] = [np.log2(a / b) for a, b in zip(d[:-1], d[1:])]
    assert min(orders["bdf2"]) >= 1.6 and orders["bdf2"][-1] >= 1.9, orders
    assert max(orders["backward_euler"]) <= 1.1, orders


def _energies(bar, m, fps, T=1.5, **settings):
    """Excess energy of the jiggle each frame after the rig stopped (t >= 0.3 s)."""
    static = Solver(bar.mesh, m, bar.J, SolverSettings(time_step=1e4))
    static.reset(jerk_and_stop(bar, 1.0))
    for _ in range(3):
        static.step(jerk_and_stop(bar, 1.0))
    E_static = static.elastic.energy(bar.mesh.X.ravel() + static.u)
    s = Solver(bar.mesh, m, bar.J, SolverSettings(time_step=1.0 / fps, **settings))
    s.reset(jerk_and_stop(bar, 0.0))
    out = []
    for k in range(1, int(round(T * fps)) + 1):
        s.step(jerk_and_stop(bar, k / fps))
        if k / fps >= 0.3:
            out.append(excess_energy(s, E_static))
    return np.array(out)


def test_bdf2_keeps_the_jiggle_energy_that_backward_euler_damps_and_neither_gains_any():
    """Pass, at 24 fps once the rig has stopped (no damping, so the exact motion keeps its
    energy): neither integrator ever raises the jiggle's energy above its value when the
    rig stopped (by more than 1e-6 of it); after one second BDF2 keeps more than 40% of
    it and backward Euler less than a tenth. Measured: BDF2 57%, backward Euler 0.4%."""
    bar, m = Bar(), material("arap", 1e5, 0.4)
    fps = 24
    kept = {}
    for integrator in ("backward_euler", "bdf2"):
        E = _energies(bar, m, fps, integrator=integrator)
        assert np.all(np.isfinite(E)) and E[0] > 0
        assert E.max() <= E[0] * (1.0 + 1e-6), integrator
        kept[integrator] = E[fps] / E[0]
    assert kept["bdf2"] > 0.4
    assert kept["backward_euler"] < 0.1


def test_max_time_step_substeps_make_backward_euler_independent_of_the_frame_rate():
    """Pass: with ``max_time_step = 1/240`` s the first attempt of a frame at 24 fps takes
    10 substeps (4 at 60 fps, 1 at 240), and the jiggle's amplitude (its peak-to-mean
    over 0.4 to 1 s) at 24 and at 60 fps is within 5% of backward Euler's at 240 fps
    (measured: 2.1% at 24 fps, where the rig is sampled 10 times more coarsely, 0.4% at
    60 fps), where without it 24 fps keeps less than half (measured 43%)."""
    assert SolverSettings(time_step=1 / 24, max_time_step=1 / 240).frame_substeps == 10
    assert SolverSettings(time_step=1 / 60, max_time_step=1 / 240).frame_substeps == 4
    assert SolverSettings(time_step=1 / 240, max_time_step=1 / 240).frame_substeps == 1
    assert SolverSettings(time_step=1 / 24, substeps=12, max_substeps=16,
                          max_time_step=1 / 240).frame_substeps == 12
    bar, m = Bar(), material("arap", 1e5, 0.4)

    def amplitude(fps, **kw):
        s = Solver(bar.mesh, m, bar.J, SolverSettings(time_step=1.0 / fps, **kw))
        s.reset(jerk_and_stop(bar, 0.0))
        u = []
        for k in range(1, int(1.0 * fps) + 1):
            r = s.step(jerk_and_stop(bar, k / fps))
            if k / fps >= 0.4:
                u.append(r.u_c)
        u = np.array(u)
        return np.abs(u - u.mean(axis=0)).max()

    ref = amplitude(240)
    assert amplitude(24) < 0.5 * ref
    for fps in (24, 60):
        assert abs(amplitude(fps, max_time_step=1 / 240) / ref - 1.0) < 0.05


def test_variable_steps_and_restarts_fall_back_to_backward_euler():
    """Pass: BDF2's coefficients are (4/3, 1/3, 2/3 h) for equal steps, and it takes a
    backward-Euler step (1, 0, h) with no previous step or after one more than twice
    shorter; a step half as long keeps BDF2 (the variable-step form, consistent:
    a - b = 1)."""
    f = step_form("bdf2", 0.1, 0.1)
    assert (f.a, f.b, f.h) == pytest.approx((4 / 3, 1 / 3, 2 / 3 * 0.1))
    for h_prev in (0.0, 0.04):
        g = step_form("bdf2", 0.1, h_prev)
        assert (g.a, g.b, g.h) == (1.0, 0.0, 0.1)
    half = step_form("bdf2", 0.05, 0.1)
    assert half.two_step and half.a - half.b == pytest.approx(1.0)
    with pytest.raises(ValueError, match="integrator"):
        step_form("verlet", 0.1, 0.1)


def test_a_bdf2_checkpoint_carries_its_previous_step():
    """Pass: a BDF2 run saved after frame 10 (``get_state``) and continued in a new solver
    (``set_state``) gives bit-identical u_c to the run that went on (with its
    factorisation dropped at the same point), and a state without the previous step is
    refused."""
    bar, m = Bar(), material("arap", 1e5, 0.4)
    settings = SolverSettings(time_step=1 / 24, integrator="bdf2")
    a = Solver(bar.mesh, m, bar.J, settings)
    a.reset(jerk_and_stop(bar, 0.0))
    for k in range(1, 11):
        a.step(jerk_and_stop(bar, k / 24))
    state = a.get_state()
    assert {"u_prev", "v_prev", "u_c_prev", "h_prev"} <= set(state)
    a.drop_factorization()
    b = Solver(bar.mesh, m, bar.J, settings)
    b.set_state(state)
    for k in range(11, 20):
        ua, ub = a.step(jerk_and_stop(bar, k / 24)).u_c, b.step(jerk_and_stop(bar, k / 24)).u_c
        assert np.array_equal(ua, ub)
    with pytest.raises(ValueError, match="u_prev"):
        b.set_state({k: v for k, v in state.items() if k != "u_prev"})
