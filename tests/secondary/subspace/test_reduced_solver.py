"""The reduced solve: equal to the full solve in the whole constrained space, invariances,
the constraint, rig rest shapes, the rig-parameter path."""

import numpy as np
import pytest

from secondary import ARAP, NewtonSettings, Solver, SolverSettings, StableNeoHookean
from secondary.elastic import inverted_elements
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


def _full_and_reduced(method, cubature, rest_shape="rest", constraint="basis", **options):
    """(largest |u_c| of the full solve, largest difference of the reduced one from it)
    over the bar's wave, in the whole constrained space; ``options`` of SolverSettings."""
    mesh, J = bar()
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24, rest_shape=rest_shape,
                              newton=NewtonSettings(tolerance=TOL, reuse_factorization=False),
                              **options)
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
    return largest, worst


@pytest.mark.parametrize("rest_shape,constraint", [("rest", "basis"), ("rest", "weights"),
                                                   ("rig", "basis")])
@pytest.mark.parametrize("method,cubature", SOLVES)
def test_whole_constrained_space_equals_the_full_solve(method, cubature, rest_shape,
                                                       constraint):
    largest, worst = _full_and_reduced(method, cubature, rest_shape, constraint)
    assert worst < 1e-6 * largest


@pytest.mark.parametrize("options", [{"mass_damping": 2.0}, {"gravity": (0.0, -9.81, 0.0)},
                                     {"mass": "consistent"}], ids=["mass_damping", "gravity",
                                                                   "consistent_mass"])
@pytest.mark.parametrize("method,cubature", SOLVES)
def test_whole_constrained_space_equals_the_full_solve_with_damping_gravity_and_mass(
        method, cubature, options):
    largest, worst = _full_and_reduced(method, cubature, **options)
    assert worst < 1e-6 * largest


@pytest.mark.parametrize("rest_shape", ["rest", "rig"])
def test_stiffness_damping_is_the_full_spaces_with_all_tets_and_rest_with_clusters(rest_shape):
    # all tets: the full space's incremental potential, K_R turned with each tet
    largest, worst = _full_and_reduced("newton", "all_tets", rest_shape, stiffness_damping=0.02)
    assert worst < 1e-6 * largest
    # clusters, even one per tet: the rest stiffness (docs/config.md, subspace), which
    # damps the twisting bar differently (2e-2 of the motion; 0.16 with the rig's shape)
    largest, worst = _full_and_reduced("newton", "clusters", rest_shape, stiffness_damping=0.02)
    assert 1e-3 * largest < worst < 0.3 * largest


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


def _mirrored_wave(mesh, J, frames=8):
    """The bar mirrored across y = 0 by both handles (every tet inverted from the rest
    shape, none from the rig's), handle 1 jerking up and twisting, with a bulge outside
    the rig's span (so that the rig's rest shape leaves a secondary motion)."""
    mirror = np.diag([1.0, -1.0, 1.0])
    bulge = np.zeros_like(mesh.X)
    bulge[:, 2] = 0.3 * np.sin(np.pi * mesh.X[:, 0] / np.ptp(mesh.X[:, 0])) * mesh.X[:, 1] ** 2
    out = []
    for f in range(frames):
        s = min(f / 3.0, 1.0)
        A = np.stack([affine(mirror, [0, 0, 0]),
                      affine(mirror @ rotation([1, 0, 0], 0.3 * s), [0, 0.4 * s, 0])])
        out.append(J @ A.reshape(-1) - mesh.X.ravel() + s * bulge.ravel())
    return out


def test_inverted_tets_are_counted_as_the_full_space_counts_them_with_the_rigs_shape():
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24, rest_shape="rig")
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=8, clusters=10), material)
    full = Solver(mesh, material, J, settings)
    red = ReducedSolver(mesh, material, J, settings, sub, ReducedSettings(method="newton"))
    frames = _mirrored_wave(mesh, J)
    full.reset(frames[0])
    red.reset(frames[0])
    moved = 0.0
    for u_r in frames:
        a, b = full.step(u_r), red.step(u_r)
        # the rig turns every tet inside out: from the rest shape all would count
        assert len(inverted_elements(mesh, mesh.X.ravel() + u_r)) == mesh.n_tets
        assert b.inverted == a.inverted == 0
        # the same count as the full solver's energy gives for the reduced frame
        assert b.inverted == len(full.elastic.inverted(mesh.X.ravel() + u_r + b.u_c))
        moved = max(moved, b.secondary_displacement)
    assert moved > 1e-3


def _wrong_difference(value):
    def difference(self, Z, D, a):
        return value
    return difference


@pytest.mark.parametrize("value", [1.0, np.nan], ids=["uphill", "nan"])
@pytest.mark.parametrize("cubature", ["clusters", "all_tets"])
def test_a_newton_step_the_line_search_cannot_take_is_reported_unconverged(
        monkeypatch, cubature, value):
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=8), material)
    red = ReducedSolver(mesh, material, J, settings, sub,
                        ReducedSettings(method="newton", cubature=cubature))
    frames = wave(mesh, J)
    red.reset(frames[0][0])
    assert red.step(frames[1][0]).converged  # the true energy descends
    # an energy whose every change is uphill (or NaN): no step is acceptable
    monkeypatch.setattr(type(red.energy), "difference", _wrong_difference(value))
    res = red.step(frames[2][0])
    assert not res.converged
    assert res.interventions == ["unconverged"]
    assert "line search" in res.warnings[0]
    assert np.all(np.isfinite(res.u_c))
    # so with a fixed iteration count
    fixed = ReducedSolver(mesh, material, J, settings, sub,
                          ReducedSettings(method="newton", cubature=cubature, iterations=3))
    fixed.reset(frames[0][0])
    res = fixed.step(frames[1][0])
    assert not res.converged and res.interventions == ["unconverged"]


def test_rig_jump_is_measured_from_the_last_advanced_frame():
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=8), material)
    red = ReducedSolver(mesh, material, J, settings, sub)
    frames = wave(mesh, J)
    red.reset(rig_params=frames[0][1])
    assert red.rig_jump(frames[0][0]) < 1e-12
    red.advance(rig_params=frames[3][1])
    assert red.rig_jump(frames[3][0]) < 1e-12
    red.advance(frames[4][0])
    assert red.rig_jump(frames[4][0]) == 0.0
    assert red.rig_jump(frames[3][0]) > 1e-3


def test_exact_cluster_rotations_reach_the_same_frames():
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=8), material)
    a, b = (ReducedSolver(mesh, material, J, settings, sub,
                          ReducedSettings(tolerance=TOL, max_iterations=5000,
                                          exact_rotations=exact)) for exact in (False, True))
    for u_r, _ in wave(mesh, J, frames=8):
        ra, rb = a.step(u_r), b.step(u_r)
        assert ra.converged and rb.converged
        assert np.max(np.abs(ra.u_c - rb.u_c)) <= 1e-7 * max(np.max(np.abs(ra.u_c)), 1e-3)
    assert ra.secondary_displacement > 1e-3
