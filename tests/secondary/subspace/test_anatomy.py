"""The anatomy of a reduced solve's error: each measure checked on a case whose answer is
known (the reduced solve against its own trajectory, a shifted copy)."""

import numpy as np
import pytest

from secondary import ARAP, SolverSettings
from secondary.subspace import ReducedSettings, ReducedSolver, SubspaceSpec, build_subspace
from secondary.subspace.anatomy import amplitude_ratio, anatomy, best_lag, relative_error
from tests.secondary.subspace.helpers import bar, wave


def _reduced():
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=8), material)
    red = ReducedSolver(mesh, material, J, settings, sub, ReducedSettings(tolerance=1e-12))
    return red, sub, wave(mesh, J, frames=12)


def test_against_its_own_trajectory_every_part_of_the_error_is_zero():
    red, sub, frames = _reduced()
    args = [{"rig_params": p} for _, p in frames]
    red.reset(rig_params=args[0]["rig_params"])
    Z = [red.advance(**a).z for a in args]
    u = np.array([sub.displacement(z).reshape(-1, 3) for z in Z])
    assert np.abs(u).max() > 0

    def render(z):
        return sub.displacement(z).reshape(-1, 3)

    out = anatomy(red, args, u, render)
    assert out["floor"] <= 1e-10
    assert out["one_step"] <= 1e-8  # restarted from its own states: the same frames
    assert out["amplitude_ratio"] == pytest.approx(1.0, abs=1e-10)
    assert out["lag_frames"] == 0 and out["err_aligned"] <= 1e-10


def test_lag_and_amplitude_of_a_shifted_scaled_signal():
    t = np.arange(60)
    ref = np.sin(2 * np.pi * t / 15)[:, None, None] * np.ones((1, 4, 3))
    late = np.roll(ref, 2, axis=0)
    late[:2] = 0
    lag, err = best_lag(late, ref)
    assert lag == 2 and err < 0.1 * relative_error(late, ref)
    assert amplitude_ratio(0.5 * ref, ref) == pytest.approx(0.5)
