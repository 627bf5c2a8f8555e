"""The one frame-solver interface (secondary.stepping.FrameSolver): the full-space solver
and the reduced solver both satisfy it, method by method and parameter by parameter, and
a rig given by its parameters steps exactly as the same rig given as a displacement."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from pipeline.demo.bars import Bar, affine, material
from secondary import FrameSolver, Solver, SolverSettings
from secondary.stepping import rig_displacement_of
from secondary.subspace import ReducedSolver, ReducedSettings, SubspaceSpec, build_subspace

PROTOCOL_METHODS = [n for n, v in vars(FrameSolver).items()
                    if not n.startswith("_") and (callable(v) or isinstance(v, property))]


def _params(fn) -> set:
    return {n for n in inspect.signature(fn).parameters if n != "self"}


@pytest.mark.parametrize("cls", [Solver, ReducedSolver])
def test_both_solvers_have_every_method_and_parameter_of_the_protocol(cls):
    assert set(PROTOCOL_METHODS) >= {"step", "reset", "get_state", "set_state",
                                     "rig_jump", "note_intervention", "drop_factorization",
                                     "backend"}
    for name in PROTOCOL_METHODS:
        want = getattr(FrameSolver, name)
        have = getattr(cls, name, None)
        assert have is not None, f"{cls.__name__} lacks {name}"
        if isinstance(want, property):
            assert isinstance(have, property), f"{cls.__name__}.{name} is not a property"
            continue
        missing = _params(want) - _params(have)
        assert not missing, f"{cls.__name__}.{name} lacks the parameters {missing}"


def _bar_and_rig():
    bar = Bar(cells=(4, 1, 1))
    frames = [bar.rig(affine(), affine(t=(0.0, 0.1 * k, 0.0))) for k in range(4)]
    params = [np.concatenate([affine().T.ravel(), affine(t=(0.0, 0.1 * k, 0.0)).T.ravel()])
              for k in range(4)]
    return bar, frames, params


def test_rig_params_are_the_lbs_pose():
    bar, frames, _ = _bar_and_rig()
    # p of the LBS Jacobian: find it by least squares and check X + u_r = J p holds
    p, *_ = np.linalg.lstsq(bar.J.toarray(), bar.X0 + frames[2], rcond=None)
    assert np.allclose(rig_displacement_of(bar.J, bar.mesh.X, rig_params=p), frames[2],
                       atol=1e-12)
    with pytest.raises(ValueError):
        rig_displacement_of(bar.J, bar.mesh.X)
    with pytest.raises(ValueError):
        rig_displacement_of(bar.J, bar.mesh.X, rig_params=p[:-1])


def test_the_full_solver_steps_alike_from_parameters_and_displacements():
    bar, frames, _ = _bar_and_rig()
    ps = [np.linalg.lstsq(bar.J.toarray(), bar.X0 + u, rcond=None)[0] for u in frames]
    settings = SolverSettings(time_step=1 / 24)
    a = Solver(bar.mesh, material("arap"), bar.J, settings)
    b = Solver(bar.mesh, material("arap"), bar.J, settings)
    assert isinstance(a, FrameSolver)
    a.reset(frames[0])
    b.reset(rig_params=ps[0])
    for u, p in zip(frames[1:], ps[1:]):
        ua, ub = a.step(u).u_c, b.step(rig_params=p).u_c
        assert np.max(np.abs(ua - ub)) <= 1e-9 * bar.size
    assert np.max(np.abs(ua)) > 1e-4 * bar.size  # the rig did move the body


def test_the_reduced_solver_is_a_frame_solver():
    bar, frames, _ = _bar_and_rig()
    settings = SolverSettings(time_step=1 / 24)
    m = material("arap")
    sub = build_subspace(bar.mesh, bar.J, settings, SubspaceSpec(modes=4, clusters=4), m)
    solver = ReducedSolver(bar.mesh, m, bar.J, settings, sub, ReducedSettings())
    assert isinstance(solver, FrameSolver)
