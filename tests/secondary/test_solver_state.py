"""``Solver.get_state`` / ``set_state`` / ``drop_factorization``: a solver continued from
a saved state computes the same bits as the one that saved it, provided that one drops
its factorisation where it saved (the checkpoint rule)."""

import numpy as np
import pytest

from rigs import lbs_jacobian
from secondary import materials as mat
from secondary.solver import Solver, SolverSettings
from secondary.tetmesh import TetMesh
from tests.conftest import box_tets


def _problem(frames=16):
    X, T = box_tets(6, 2, 2, size=(3.0, 0.6, 0.6), origin=(0.0, -0.3, -0.3))
    w = np.clip(1.0 - X[:, 0] / 3.0, 0, 1)
    mesh = TetMesh(X, T)
    J = lbs_jacobian(X, np.column_stack([w, 1 - w]))
    rig = []
    for f in range(frames):
        s = min(f / 5.0, 1.0)
        A = np.stack([np.hstack([np.eye(3), np.zeros((3, 1))]),
                      np.hstack([np.eye(3), [[0.0], [0.5 * s], [0.1 * s]]])])
        rig.append(J @ A.reshape(-1) - X.ravel())
    settings = SolverSettings(time_step=1 / 24, momentum_leaking=True)
    return mesh, J, rig, settings


def _solver(mesh, J, settings):
    return Solver(mesh, mat.StableNeoHookean(mu=2e4, lam=4e4), J, settings)


def test_resume_from_a_state_is_bit_identical_to_dropping_the_factorisation():
    mesh, J, rig, settings = _problem()
    k = 7
    a = _solver(mesh, J, settings)
    a.reset(rig[0])
    ua = []
    for i, u_r in enumerate(rig):
        ua.append(a.step(u_r).u_c)
        if i + 1 == k:
            saved = a.get_state()
            a.drop_factorization()
    b = _solver(mesh, J, settings)
    b.set_state({name: v.copy() for name, v in saved.items()})
    ub = [b.step(u_r).u_c for u_r in rig[k:]]
    for x, y in zip(ua[k:], ub):
        assert np.array_equal(x, y)
    assert np.abs(ua[-1]).max() > 1e-4  # there is secondary motion to get wrong


def test_the_state_is_a_copy_of_every_field():
    mesh, J, rig, settings = _problem(4)
    s = _solver(mesh, J, settings)
    s.reset(rig[0])
    s.step(rig[1])
    state = s.get_state()
    assert set(state) == set(Solver.STATE_FIELDS)
    state["u"][:] = 0.0
    assert np.abs(s.u).max() > 0


def test_set_state_refuses_a_wrong_state():
    mesh, J, rig, settings = _problem(2)
    s = _solver(mesh, J, settings)
    good = s.get_state()
    with pytest.raises(ValueError, match="lacks v"):
        s.set_state({k: v for k, v in good.items() if k != "v"})
    with pytest.raises(ValueError, match="has 3 values"):
        s.set_state(good | {"u": np.zeros(3)})
    with pytest.raises(ValueError, match="NaN"):
        s.set_state(good | {"u_c": np.full(mesh.n_dofs, np.nan)})
