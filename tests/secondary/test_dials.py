"""The dials (secondary/dials.py): a body's first constrained mode, the stiffness that
puts it at a frequency, the stiffness damping that gives it a damping ratio, and a
released cantilever that moves at the dial whatever its size."""

import numpy as np
import pytest
import scipy.linalg as sla

from rigs import lbs_jacobian
from secondary import (ARAP, ElasticEnergy, FixedCorotated, Linear, MassSpring,
                       NewtonSettings, Solver, SolverSettings, StableNeoHookean,
                       SurfaceMesh, TetMesh, dials, lame, leaking_weights)
from secondary.dials import (first_constrained_mode, integrated_response,
                             scale_stiffness, stiffness_damping_for, stiffness_scale_for)
from secondary.mass import consistent_mass, lumped_mass
from tests.conftest import box_tets
from tests.secondary.surface_meshes import grid

#: eigenvalues against the dense reference, relative (round-off of a 100-dof eigh)
EIG_RTOL = 1e-9
#: |C x| / (|C| |x|) of the mode
CONSTRAINT_RTOL = 1e-12
#: the acceptance bound of issue 11: the measured frequency within 10% of the dial
FREQUENCY_RTOL = 0.10
#: the two sizes' tip motions over their length: measured 8e-12 apart (Newton's
#: tolerance is relative to the body's size, so the runs are the same numbers scaled)
SIZE_AGREEMENT = 1e-6

MU, LAM = lame(1e5, 0.3)
HZ = 3.0
FPS = 240


def beam(length, cells=(8, 2, 2), clamp=0.1):
    """A box beam along x, ``length / 8`` square, with one LBS handle whose weight is 1
    on the clamped end (``x < clamp * length``) and 0 elsewhere: the constraint holds
    that end's affine moments (a cantilever in complementary-dynamics terms)."""
    a = length / 8
    X, T = box_tets(*cells, size=(length, a, a), origin=(0.0, -a / 2, -a / 2))
    W = (X[:, 0] < clamp * length).astype(float)[:, None]
    return TetMesh(X, T), lbs_jacobian(X, W)


def reference_omega2(mesh, material, J, settings):
    """Dense reference: the constraint matrix built here from scratch, a null-space basis
    and scipy's generalised eigh."""
    M = (lumped_mass if settings.mass == "lumped" else consistent_mass)(mesh, settings.density)
    MJ = (M @ J).toarray()
    if settings.momentum_leaking:
        MJ = np.repeat(leaking_weights(mesh), 3)[:, None] * MJ
    Z = sla.null_space(MJ.T)
    K = ElasticEnergy(mesh, material).hessian(mesh.X.ravel()).toarray()
    w = sla.eigh(Z.T @ K @ Z, Z.T @ M.toarray() @ Z, eigvals_only=True, subset_by_index=(0, 0))
    return w[0], MJ.T, M


CASES = {"lumped": {}, "consistent": {"mass": "consistent"},
         "leaking": {"momentum_leaking": True}}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("painted", [False, True])
def test_first_mode_matches_a_dense_reference(case, painted):
    """Pass: w^2 equals the dense null-space reference to EIG_RTOL, the shape keeps the
    constraint to CONSTRAINT_RTOL and is M-normalised; with a painted (per-element)
    stiffness and density too. Leaking needs interior vertices in the held region: a
    thicker beam held over its first third."""
    cells, clamp = ((4, 3, 3), 0.3) if case == "leaking" else ((4, 2, 2), 0.1)
    mesh, J = beam(1.0, cells, clamp)
    rng = np.random.default_rng(3)
    k = rng.uniform(0.5, 2.0, mesh.n_tets) * 2 * MU if painted else 2 * MU
    rho = rng.uniform(800, 1200, mesh.n_tets) if painted else 1000.0
    settings = SolverSettings(time_step=1 / FPS, density=rho, **CASES[case])
    material = ARAP(k=k)
    mode = first_constrained_mode(mesh, material, J, settings)
    w2, C, M = reference_omega2(mesh, material, J, settings)
    assert mode.omega2 == pytest.approx(w2, rel=EIG_RTOL)
    assert mode.hz == pytest.approx(np.sqrt(w2) / (2 * np.pi), rel=EIG_RTOL)
    x = mode.shape
    assert np.linalg.norm(C @ x) / (np.linalg.norm(C, 2) * np.linalg.norm(x)) < CONSTRAINT_RTOL
    assert x @ (M @ x) == pytest.approx(1.0, rel=1e-12)


def test_consistent_mass_by_subspace_iteration(monkeypatch):
    """Pass: the iterative consistent-mass path (forced on a small mesh) gives the dense
    reference's w^2 to EIG_RTOL."""
    monkeypatch.setattr(dials, "DENSE_LIMIT", 0)
    mesh, J = beam(1.0, (6, 2, 2))
    settings = SolverSettings(time_step=1 / FPS, mass="consistent")
    material = Linear(MU, LAM)
    mode = first_constrained_mode(mesh, material, J, settings)
    assert mode.omega2 == pytest.approx(reference_omega2(mesh, material, J, settings)[0],
                                        rel=EIG_RTOL)


MATERIALS = {"linear": Linear(MU, LAM), "arap": ARAP(k=2 * MU),
             "corotated": FixedCorotated(MU, LAM),
             "neohookean": StableNeoHookean.from_lame(MU, LAM),
             "painted": Linear(np.linspace(0.5, 2, 96) * MU, np.linspace(2, 0.5, 96) * LAM)}


@pytest.mark.parametrize("name", MATERIALS)
def test_scaled_material_has_its_first_mode_at_the_dial(name):
    """Pass: every model (stable neo-Hookean stores lam_lame + mu, also linear in the
    moduli; a painted map keeps its shape) scaled by stiffness_scale_for(3 Hz) has its
    first constrained mode at 3 Hz to 1e-9; the scale of a 1000x smaller body is 1e-6 of
    it (stiffness as the square of the size at a fixed density)."""
    mesh, J = beam(1.0, (4, 2, 2))
    settings = SolverSettings(time_step=1 / FPS)
    material = MATERIALS[name]
    s = stiffness_scale_for(HZ, mesh, material, J, settings)
    scaled = scale_stiffness(material, s)
    assert type(scaled) is type(material)
    assert first_constrained_mode(mesh, scaled, J, settings).hz == pytest.approx(HZ, rel=1e-9)
    if name == "painted":
        np.testing.assert_allclose(scaled.mu / material.mu, s, rtol=1e-14)
    small, J_small = beam(1e-3, (4, 2, 2))
    assert stiffness_scale_for(HZ, small, material, J_small, settings) == \
        pytest.approx(1e-6 * s, rel=1e-9)


def dominant_frequency(y, dt):
    """Hz of the largest peak of ``y``'s spectrum: Hann window, 16x zero padding and a
    parabola through the log magnitudes about the peak."""
    y = (y - y.mean()) * np.hanning(len(y))
    n = 16 * len(y)
    F = np.abs(np.fft.rfft(y, n))
    k = int(np.argmax(F[1:])) + 1
    a, b, c = np.log(F[k - 1:k + 2])
    return (k + 0.5 * (a - c) / (a - 2 * b + c)) / (n * dt)


def release(length, material, settings, seconds):
    """The beam bent by a tip load (1% of its length at the tip) along its first mode's
    tip direction and let go, the rig still. Returns the tip's displacement along that
    direction over the length, one value per step. (The tets' diagonals make the two
    bending directions differ by 8% in frequency: a load along an axis would beat.)"""
    mesh, J = beam(length)
    scaled = scale_stiffness(material, stiffness_scale_for(HZ, mesh, material, J, settings))
    mode = first_constrained_mode(mesh, scaled, J, settings)
    tip = np.flatnonzero(np.isclose(mesh.X[:, 0], length))
    e = mode.shape.reshape(-1, 3)[tip].mean(axis=0)
    e /= np.linalg.norm(e)
    f = np.zeros_like(mesh.X)
    f[tip] = e
    _, C, _ = reference_omega2(mesh, scaled, J, settings)
    Z = sla.null_space(C)
    K = ElasticEnergy(mesh, scaled).hessian(mesh.X.ravel()).toarray()
    u = Z @ np.linalg.solve(Z.T @ K @ Z, Z.T @ f.ravel())
    u *= 0.01 * length / (u.reshape(-1, 3)[tip].mean(axis=0) @ e)
    solver = Solver(mesh, scaled, J, settings)
    zero = np.zeros(mesh.n_dofs)
    solver.set_state(dict(u=u, v=zero, u_c=u, u_r=zero, u_prev=u, v_prev=zero, u_c_prev=u,
                          h_prev=0.0))
    out = []
    for _ in range(int(seconds * FPS)):
        out.append(solver.step(zero).u_c.reshape(-1, 3)[tip].mean(axis=0) @ e)
    return np.array(out) / length


def test_released_cantilever_jiggles_at_the_dial_at_two_sizes():
    """The acceptance test of issue 11's ``jiggle``. Pass: a 3 mm and a 3 m cantilever
    set to 3 Hz, released from a bend of 1% of their length (damping off, backward
    Euler at 1/240 s, 2 s), jiggle at a dominant frequency within 10% of 3 Hz (measured:
    2.994 Hz at both; backward Euler itself lengthens the period by 0.1%), and their
    tip motions over their lengths agree to SIZE_AGREEMENT (the same dials move alike)."""
    settings = SolverSettings(time_step=1 / FPS)
    tips = [release(length, Linear(MU, LAM), settings, 2.0) for length in (3e-3, 3.0)]
    for y in tips:
        assert abs(dominant_frequency(y, 1 / FPS) / HZ - 1) < FREQUENCY_RTOL
        assert np.max(np.abs(y)) > 0.005  # it moved
    assert np.max(np.abs(tips[0] - tips[1])) < SIZE_AGREEMENT * np.max(np.abs(tips[1]))


def damping_of_peaks(y):
    """Damping ratio from the log decrement of the positive peaks after the start (a
    least-squares line through their logs)."""
    peaks = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] > y[2:]) & (y[1:-1] > 0)) + 1
    slope = np.polyfit(np.arange(len(peaks)), np.log(y[peaks]), 1)[0]
    return -slope / np.hypot(2 * np.pi, slope), len(peaks)


def test_damping_ratio_dial_gives_the_log_decrement():
    """Pass: with damping_ratio 0.1 (stiffness damping from stiffness_damping_for),
    BDF2 at 1/240 s (its own damping 1e-4 here, integrated_response), the log decrement
    of the tip's peaks over 1.5 s gives a damping ratio within 2% of what
    integrated_response predicts for the dial (measured 0.0998 against 0.0997) and
    within 3% of the dial. Factorisation reuse is off: a reused (stale) Hessian stops
    Newton within its tolerance (1e-6 of the body's size) of the minimiser, short of it
    every step, which at tips of 1e-3 of the size measured 0.104 (an extra 4%)."""
    zeta = 0.1
    settings = SolverSettings(time_step=1 / FPS, integrator="bdf2",
                              stiffness_damping=stiffness_damping_for(zeta, HZ),
                              newton=NewtonSettings(reuse_factorization=False))
    y = release(0.3, Linear(MU, LAM), settings, 1.5)
    measured, n_peaks = damping_of_peaks(y)
    assert n_peaks >= 4
    _, expected = integrated_response(HZ, zeta, 1 / FPS, "bdf2")
    assert measured == pytest.approx(expected, rel=0.02)
    assert measured == pytest.approx(zeta, rel=0.03)


def test_stiffness_damping_and_the_integrators_own():
    """Pass: beta = 2 zeta / w; undamped, backward Euler shows about w h / 2 and BDF2
    about (w h)^3 / 4 (within 2% of those leading terms at 3 Hz, 1/240 s), both at the
    dial's frequency within 0.3%."""
    w = 2 * np.pi * HZ
    assert stiffness_damping_for(0.2, HZ) == pytest.approx(0.4 / w, rel=1e-14)
    assert stiffness_damping_for(0.0, HZ) == 0.0
    h = 1 / FPS
    hz_be, z_be = integrated_response(HZ, 0.0, h, "backward_euler")
    hz_bdf, z_bdf = integrated_response(HZ, 0.0, h, "bdf2")
    assert z_be == pytest.approx(w * h / 2, rel=0.02)
    assert z_bdf == pytest.approx((w * h) ** 3 / 4, rel=0.02)
    assert hz_be == pytest.approx(HZ, rel=3e-3) and hz_bdf == pytest.approx(HZ, rel=3e-3)
    assert integrated_response(HZ, 0.1, 1e-5, "bdf2")[1] == pytest.approx(0.1, rel=1e-4)


def test_a_surface_is_refused():
    """Pass: a mass-spring surface (and a tet mesh with a mass-spring material) is
    refused with a message saying jiggle needs a tet material."""
    X, F = grid()
    J = lbs_jacobian(X, np.ones((len(X), 1)))
    settings = SolverSettings(time_step=1 / FPS)
    with pytest.raises(ValueError, match="jiggle needs a tet material"):
        first_constrained_mode(SurfaceMesh(X, F), MassSpring(10.0), J, settings)
    mesh, J = beam(1.0, (2, 1, 1))
    with pytest.raises(ValueError, match="jiggle needs a tet material"):
        stiffness_scale_for(HZ, mesh, MassSpring(10.0), J, settings)


@pytest.mark.parametrize("rig, free", [("no_weights", 6), ("one_vertex", 3),
                                       ("leaking_surface", None), ("consistent", 6)])
def test_free_rigid_motions_are_skipped_for_the_first_mode_that_deforms(rig, free):
    """Pass: a rig whose constraint does not hold some rigid motions (no weights: all
    six; one vertex held: the three turns about it; momentum leaking on a beam whose held
    end is all surface but one vertex) gives the lowest mode that deforms the body, the
    dense reference's lowest eigenvalue above round-off, with the free motions counted
    (not refused: the solver runs such bodies, the rigid motions just carry no jiggle)."""
    mesh, J = beam(1.0, (4, 2, 2))
    leaking = rig == "leaking_surface"
    if rig != "leaking_surface":
        W = np.zeros((mesh.n_vertices, 1))
        if rig == "one_vertex":
            W[0] = 1.0
        J = lbs_jacobian(mesh.X, W)
    settings = SolverSettings(time_step=1 / FPS, momentum_leaking=leaking,
                              mass="consistent" if rig == "consistent" else "lumped")
    material = ARAP(k=2 * MU)
    mode = first_constrained_mode(mesh, material, J, settings)
    M = (lumped_mass if settings.mass == "lumped" else consistent_mass)(mesh, settings.density)
    MJ = (M @ J).toarray()
    if leaking:
        MJ = np.repeat(leaking_weights(mesh), 3)[:, None] * MJ
    Z = sla.null_space(MJ.T) if np.any(MJ) else np.eye(mesh.n_dofs)
    K = ElasticEnergy(mesh, material).hessian(mesh.X.ravel()).toarray()
    w = sla.eigh(Z.T @ K @ Z, Z.T @ M.toarray() @ Z, eigvals_only=True,
                 subset_by_index=(0, 7))
    deforming = w[w > 1e-9 * w.max()]
    assert mode.omega2 == pytest.approx(deforming[0], rel=1e-7)
    assert mode.free_modes == int(np.sum(w <= 1e-9 * w.max()))
    if free is not None:
        assert mode.free_modes == free
    else:
        assert mode.free_modes >= 1


def test_a_body_of_only_free_motions_is_refused():
    """Pass: two loose beams with no rig hold twelve rigid motions, more than a body's
    six: no deforming mode is among the lowest seven, and it is refused."""
    mesh, _ = beam(1.0, (2, 1, 1))
    X = np.vstack([mesh.X, mesh.X + [0.0, 1.0, 0.0]])
    T = np.vstack([mesh.T, mesh.T + mesh.n_vertices])
    two = TetMesh(X, T)
    J = lbs_jacobian(X, np.zeros((len(X), 1)))
    settings = SolverSettings(time_step=1 / FPS)
    with pytest.raises(ValueError, match="leaves the body free.*no jiggle frequency"):
        first_constrained_mode(two, ARAP(k=2 * MU), J, settings)


def test_bad_dials_are_refused():
    mesh, J = beam(1.0, (2, 1, 1))
    settings = SolverSettings(time_step=1 / FPS)
    with pytest.raises(ValueError, match="jiggle must be positive"):
        stiffness_scale_for(0.0, mesh, ARAP(k=1.0), J, settings)
    with pytest.raises(ValueError, match="damping_ratio must be >= 0"):
        stiffness_damping_for(-0.1, HZ)
    with pytest.raises(ValueError, match="stiffness scale must be positive"):
        scale_stiffness(ARAP(k=1.0), np.nan)
    with pytest.raises(ValueError, match="no stiffness parameters"):
        scale_stiffness(MassSpring(1.0), 2.0)
