"""The reduced solve: equal to the full solve in the whole constrained space, invariances,
the constraint, rig rest shapes, the rig-parameter path."""

import numpy as np
import pytest

from secondary import ARAP, NewtonSettings, Solver, SolverSettings, StableNeoHookean
from secondary.subspace import (ReducedSettings, ReducedSolver, SubspaceError, SubspaceSpec,
                                build_subspace, constraint_matrix)
from secondary.subspace.eigenmodes import free_dimension
from tests.secondary.subspace.helpers import affine, bar, rotation, wave

#: the full solver's tolerance and the reduced one's, in body sizes
TOL = 1e-10

SOLVES = [("local_global", "clusters"), ("newton", "clusters"), ("newton", "all_tets")]


def _full_subspace(mesh, J, settings, material, constraint="basis"):
    C, _, _ = constraint_matrix(mesh, J, settings)
    conditions = "vertex" if constraint == "basis" else "weights"
    spec = SubspaceSpec(modes=free_dimension(mesh, C, conditions), clusters=mesh.n_tets,
                        constraint=constraint)
    return build_subspace(mesh, J, settings, spec, material)


@pytest.mark.parametrize("rest_shape,constraint", [("rest", "basis"), ("rest", "weights"),
                                                   ("rig", "basis")])
@pytest.mark.parametrize("method,cubature", SOLVES)
def test_whole_constrained_space_equals_the_full_solve(method, cubature, rest_shape,
                                                       constraint):
    mesh, J = bar()
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24, rest_shape=rest_shape,
                              newton=NewtonSettings(tolerance=TOL, reuse_factorization=False))
    sub = _full_subspace(mesh, J, settings, material, constraint)
    C, _, _ = constraint_matrix(mesh, J, settings)
    assert sub.dim == mesh.n_dofs - np.linalg.matrix_rank(C)
    full = Solver(mesh, material, J, settings)
    red = ReducedSolver(mesh, material, J, settings, sub,
                        ReducedSettings(method=method, cubature=cubature, tolerance=TOL,
                                        max_iterations=5000))
    # with the rig's rest shape an LBS rig alone leaves no secondary motion (its inertia is
    # in the span of the constraint forces): add a motion outside the rig's span
    frames = wave(mesh, J, bulge=0.0 if rest_shape == "rest" else 0.5)
    full.reset(frames[0][0])
    red.reset(frames[0][0])
    worst, largest = 0.0, 0.0
    for u_r, _ in frames:
        a, b = full.step(u_r), red.step(u_r)
        assert b.converged
        worst = max(worst, np.max(np.abs(a.u_c - b.u_c)))
        largest = max(largest, np.max(np.abs(a.u_c)))
    assert largest > 3e-3 * mesh.diameter  # a visible secondary motion
    assert worst < 1e-6 * largest


@pytest.mark.parametrize("method", ["local_global", "newton"])
def test_rigid_rig_motion_gives_no_secondary_motion(method):
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=10, clusters=15), material)
    red = ReducedSolver(mesh, material, J, settings, sub, ReducedSettings(method=method))
    for f in range(12):
        A = affine(rotation([1, 2, 0.5], 0.25 * f), [0.3 * f, -0.1 * f * f, 0.05 * f])
        p = np.stack([A, A]).reshape(-1)
        res = red.step(J @ p - mesh.X.ravel())
        assert np.max(np.abs(res.u_c)) < 1e-9 * mesh.diameter
        assert res.constraint_residual == 0.0


def test_constraint_holds_every_frame_with_leaking_and_few_clusters():
    mesh, J = bar(6, 3, 3, width=0.9)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24, momentum_leaking=True)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=8, clusters=10), material)
    red = ReducedSolver(mesh, material, J, settings, sub)
    C, _, _ = constraint_matrix(mesh, J, settings)
    moved = 0.0
    for u_r, _ in wave(mesh, J):
        res = red.step(u_r)
        assert res.converged
        assert res.constraint_residual < 1e-10
        direct = np.linalg.norm(C @ res.u_c) / (np.linalg.norm(C, 2) * np.linalg.norm(res.u_c))
        assert direct < 1e-10 and abs(direct - res.constraint_residual) < 1e-12
        moved = max(moved, res.secondary_displacement)
    assert moved > 1e-3


def test_rig_parameters_give_the_same_frames_as_rig_displacements():
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24, substeps=2)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=8), material)
    a = ReducedSolver(mesh, material, J, settings, sub)
    b = ReducedSolver(mesh, material, J, settings, sub)
    frames = wave(mesh, J)
    a.reset(frames[0][0])
    b.reset(rig_params=frames[0][1])
    for u_r, p in frames:
        za, zb = a.advance(u_r).z, b.advance(rig_params=p).z
        assert np.allclose(za, zb, atol=1e-10 * (1 + np.abs(za).max()))
    with pytest.raises(ValueError, match="do not give the rig displacement"):
        ReducedSolver(mesh, material, J, settings, sub).step(frames[3][0], rig_params=frames[4][1])


def test_held_rig_pose_with_rig_rest_shape_stays_still():
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24, rest_shape="rig")
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=8, clusters=10), material)
    red = ReducedSolver(mesh, material, J, settings, sub)
    u_r, _ = wave(mesh, J)[-1]  # bent and twisted
    red.reset(u_r)
    for _ in range(5):
        assert np.max(np.abs(red.step(u_r).u_c)) < 1e-10 * mesh.diameter


def test_neohookean_newton_and_the_limits_of_local_global():
    mesh, J = bar(4, 2, 2)
    material = StableNeoHookean(mu=2e4, lam=4e4)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=8, clusters=12), material)
    with pytest.raises(ValueError, match="newton"):
        ReducedSolver(mesh, material, J, settings, sub, ReducedSettings(method="local_global"))
    red = ReducedSolver(mesh, material, J, settings, sub, ReducedSettings(method="newton"))
    for u_r, _ in wave(mesh, J):
        res = red.step(u_r)
        assert res.converged and res.max_energy_change <= 0.0
    assert res.secondary_displacement > 1e-3


def test_a_subspace_of_another_mesh_or_rig_is_refused():
    mesh, J = bar(4, 2, 2)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=4, clusters=4), ARAP(k=1e4))
    other, J2 = bar(5, 2, 2)
    with pytest.raises(SubspaceError, match="mesh"):
        ReducedSolver(other, ARAP(k=1e4), J2, settings, sub)
    with pytest.raises(SubspaceError, match="constraint"):
        ReducedSolver(mesh, ARAP(k=1e4), J, SolverSettings(time_step=1 / 24, density=500.0,
                                                          momentum_leaking=True), sub)


def test_state_round_trip_resumes_the_same_frames():
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=8), material)
    frames = wave(mesh, J)
    a = ReducedSolver(mesh, material, J, settings, sub)
    for u_r, _ in frames[:6]:
        a.step(u_r)
    saved = a.get_state()
    rest = [a.step(u_r).u_c for u_r, _ in frames[6:]]
    b = ReducedSolver(mesh, material, J, settings, sub)
    b.set_state(saved)
    again = [b.step(u_r).u_c for u_r, _ in frames[6:]]
    assert np.array_equal(np.array(rest), np.array(again))
    with pytest.raises(ValueError, match="missing"):
        b.set_state({k: v for k, v in saved.items() if k != "energy_0"})
