"""Mass-spring surface energy: derivatives against finite differences, projection,
invariances, and one backward-Euler step with the existing solver pieces (the mesh is
tested in test_surface.py, its masses in test_mass.py)."""

import numpy as np
import pytest
import scipy.sparse as sp

from secondary.constraint import KKTSolver, OrthonormalConstraint
from secondary.incremental_potential import IncrementalPotential
from secondary.linsolve import make_spd_solver
from secondary.mass import surface_element_mass, surface_lumped_mass
from secondary.newton import NewtonSettings, newton
from secondary.springs import COLLAPSED_LENGTH, SpringEnergy
from secondary.surface import SurfaceMesh
from tests.secondary.surface_meshes import grid

GRAD_RTOL = 1e-6
HESS_RTOL = 1e-5
EPS = 1e-6


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _fd_gradient(f, x, eps=EPS):
    g = np.empty_like(x)
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = eps
        g[i] = (f(x + e) - f(x - e)) / (2 * eps)
    return g


def _fd_hessian(grad, x, eps=EPS):
    return np.column_stack([(grad(x + eps * e) - grad(x - eps * e)) / (2 * eps)
                            for e in np.eye(len(x))])


def _energy(rng, mesh, bending=True):
    """Springs with random per-spring stretch moduli and a scalar bending modulus."""
    k = 200.0 * (1.0 + rng.random(len(mesh.edges)))
    return SpringEnergy(mesh, k, bending_stiffness=50.0 if bending else 0.0)


def test_spring_stiffness_is_modulus_times_area_over_length_squared():
    X, F = grid(2, 2)
    mesh = SurfaceMesh(X, F)
    E = SpringEnergy(mesh, 10.0, bending_stiffness=2.0)
    e, b = len(mesh.edges), len(mesh.bending_pairs)
    assert E.n_springs == e + b and E.n_stretch == e
    assert E.assembler.element_dofs.shape == (e + b, 6)
    i, j = E.springs[7]
    np.testing.assert_array_equal(E.assembler.element_dofs[7],
                                  [3 * i, 3 * i + 1, 3 * i + 2, 3 * j, 3 * j + 1, 3 * j + 2])
    np.testing.assert_allclose(E.stiffness[:e], 10.0 * mesh.edge_areas / E.rest_lengths[:e] ** 2)
    np.testing.assert_allclose(E.stiffness[e:], 2.0 * mesh.bending_areas / E.rest_lengths[e:] ** 2)
    # a uniform stretch by (1 + s) stores 1/2 k (s L)^2 = 1/2 modulus s^2 A per spring
    s = 0.01
    assert SpringEnergy(mesh, 10.0).energy((1 + s) * X) == pytest.approx(0.5 * 10.0 * s * s * 1.0)
    assert SpringEnergy(mesh, 10.0).n_springs == e  # no bending springs by default


@pytest.mark.parametrize("bending", [False, True])
def test_spring_gradient_and_hessian_match_finite_differences(rng, bending):
    X, F = grid(3, 3)
    mesh = SurfaceMesh(X, F)
    E = _energy(rng, mesh, bending)
    x = (X + 0.12 * rng.normal(size=X.shape)).ravel()
    l = E.lengths(x)
    assert np.any(l < E.rest_lengths) and np.any(l > E.rest_lengths)  # both kinds
    g = E.gradient(x)
    g_fd = _fd_gradient(E.energy, x)
    assert np.linalg.norm(g - g_fd) <= GRAD_RTOL * np.linalg.norm(g)
    np.testing.assert_allclose(E.gradient(x.reshape(-1, 3)), g)  # (n, 3) input
    H = E.hessian(x, project=False)
    assert sp.isspmatrix_csr(H) and H.shape == (mesh.n_dofs, mesh.n_dofs)
    H = H.toarray()
    H_fd = _fd_hessian(E.gradient, x)
    assert np.linalg.norm(H - H_fd) <= HESS_RTOL * np.linalg.norm(H)
    assert np.linalg.eigvalsh(H).min() < -1e-6 * np.abs(H).max()  # compression: indefinite
    d = rng.normal(size=len(x))
    Hd = E.hessian(x, project=False, diagonal=d).toarray()
    np.testing.assert_allclose(Hd, H + np.diag(d), atol=1e-12 * np.abs(H).max())


def test_projected_hessian_is_psd_and_exact_for_stretched_springs(rng):
    X, F = grid(3, 3)
    mesh = SurfaceMesh(X, F)
    E = _energy(rng, mesh)
    x = (X + 0.12 * rng.normal(size=X.shape)).ravel()
    Hp = E.hessian(x, project=True).toarray()
    np.testing.assert_allclose(Hp, Hp.T, atol=1e-12 * np.abs(Hp).max())
    assert np.linalg.eigvalsh(Hp).min() >= -1e-10 * np.abs(Hp).max()
    Kp, K = E.element_hessians(x, project=True), E.element_hessians(x, project=False)
    stretched = E.lengths(x) >= E.rest_lengths
    assert 0 < stretched.sum() < len(stretched)
    np.testing.assert_array_equal(Kp[stretched], K[stretched])
    assert np.all(np.abs(Kp[~stretched] - K[~stretched]).max(axis=(1, 2)) > 0)
    # every spring stretched: the projection changes nothing
    xs = ((1.3 * X) @ _rotation([1, 2, 3], 0.4).T + [0.1, 0.2, -0.3]).ravel()
    assert np.all(E.lengths(xs) > E.rest_lengths)
    np.testing.assert_array_equal(E.hessian(xs, project=True).toarray(),
                                  E.hessian(xs, project=False).toarray())


@pytest.mark.parametrize("bending", [False, True])
def test_rest_and_rigid_motions_have_zero_energy_and_gradient(rng, bending):
    trimesh = pytest.importorskip("trimesh")
    ico = trimesh.creation.icosphere(subdivisions=1)
    mesh = SurfaceMesh(ico.vertices, ico.faces)
    E = _energy(rng, mesh, bending)
    X = mesh.X
    for x in (X, X @ _rotation([0.3, -1, 0.5], 2.1).T + [1.0, -2.0, 0.5]):
        assert abs(E.energy(x)) < 1e-20
        assert np.abs(E.element_energies(x)).max() < 1e-20
        np.testing.assert_allclose(E.gradient(x), 0.0, atol=1e-10)
    assert E.energy(1.01 * X) > 1e-4  # the check can fail
    assert len(E.inverted(X)) == 0 and E.inverted(X).dtype.kind == "i"
    assert E.max_feasible_step(X, rng.normal(size=X.size)) == 1.0


def test_stiffness_per_spring_broadcasts(rng):
    X, F = grid(3, 3)
    mesh = SurfaceMesh(X, F)
    x = X + 0.1 * rng.normal(size=X.shape)
    e, b = len(mesh.edges), len(mesh.bending_pairs)
    scalar = SpringEnergy(mesh, 7.0, 3.0)
    arrays = SpringEnergy(mesh, np.full(e, 7.0), np.full(b, 3.0))
    assert arrays.energy(x) == pytest.approx(scalar.energy(x), rel=1e-14)
    ks, kb = rng.random(e), rng.random(b)
    both = SpringEnergy(mesh, ks, kb)
    only_stretch = SpringEnergy(mesh, ks)
    only_bend = SpringEnergy(mesh, np.zeros(e), kb)
    np.testing.assert_allclose(both.element_energies(x)[:e], only_stretch.element_energies(x))
    assert both.energy(x) == pytest.approx(only_stretch.energy(x) + only_bend.energy(x))
    with pytest.raises(ValueError, match=f"one value per spring \\({e}\\)"):
        SpringEnergy(mesh, np.ones(e + 1))
    with pytest.raises(ValueError, match=f"one value per spring \\({b}\\)"):
        SpringEnergy(mesh, 1.0, np.ones(3))
    with pytest.raises(ValueError, match="nonnegative"):
        SpringEnergy(mesh, -1.0)
    with pytest.raises(ValueError, match="3 per vertex"):
        scalar.energy(x.ravel()[:-1])


def test_collapsed_spring_gives_finite_values(rng):
    X, F = grid(2, 2)
    mesh = SurfaceMesh(X, F)
    E = _energy(rng, mesh)
    s = 4
    i, j = E.springs[s]
    for gap in (0.0, 0.1 * COLLAPSED_LENGTH, 1e-7):
        x = X + 0.01 * rng.normal(size=X.shape)
        x[j] = x[i] + gap * E.rest_lengths[s] * np.array([0.6, 0.0, 0.8])
        assert E.lengths(x)[s] == pytest.approx(gap * E.rest_lengths[s], abs=1e-18)
        k, L = E.stiffness[s], E.rest_lengths[s]
        assert E.element_energies(x)[s] == pytest.approx(0.5 * k * L * L, rel=1e-6)
        assert np.all(np.isfinite(E.gradient(x)))
        assert np.linalg.norm(E.element_gradients(x)[s]) == pytest.approx(np.sqrt(2) * k * L,
                                                                          rel=1e-6)
        for project in (True, False):
            assert np.all(np.isfinite(E.element_hessians(x, project)))
            assert np.all(np.isfinite(E.hessian(x, project).data))
        Hp = E.hessian(x, project=True).toarray()
        assert np.linalg.eigvalsh(Hp).min() >= -1e-10 * np.abs(Hp).max()
        if gap < COLLAPSED_LENGTH:  # the projected form along the rest direction
            N = E.rest_directions[s]
            K = k * np.outer(N, N)
            np.testing.assert_allclose(E.element_hessians(x, False)[s],
                                       np.block([[K, -K], [-K, K]]), rtol=1e-12)
    E0 = SpringEnergy(mesh, 1.0)
    x = X.copy()
    x[:] = 0.0  # every vertex at one point
    assert np.all(np.isfinite(E0.gradient(x))) and np.all(np.isfinite(E0.hessian(x).data))


def test_folded_rest_shape_rejects_bending_springs():
    # two triangles folded flat onto each other: their opposite vertices coincide
    X = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, 1, 0]], float)
    F = np.array([[0, 1, 2], [1, 0, 3]])
    mesh = SurfaceMesh(X, F)
    np.testing.assert_array_equal(mesh.bending_pairs, [[2, 3]])
    SpringEnergy(mesh, 1.0)  # stretch only: fine
    with pytest.raises(ValueError, match="zero rest length"):
        SpringEnergy(mesh, 1.0, bending_stiffness=1.0)
    # a triangle doubled with the opposite orientation: its edges are shared by two
    # triangles that have the same opposite vertex, so no bending spring
    double = SurfaceMesh(X[:3], [[0, 1, 2], [1, 0, 2]])
    assert len(double.edges) == 3 and double.bending_pairs.shape == (0, 2)
    assert SpringEnergy(double, 1.0, bending_stiffness=1.0).n_springs == 3


# --- with the solver pieces -----------------------------------------------------------

def _cape(rng, bending=True):
    X, F = grid(3, 3)
    X = X.copy()
    X[:, 2] = 0.1 * np.sin(3 * X[:, 0])  # not flat
    mesh = SurfaceMesh(X, F)
    return mesh, _energy(rng, mesh, bending)


@pytest.mark.parametrize("damped", [False, True])
def test_incremental_potential_with_springs_matches_finite_differences(rng, damped):
    mesh, E = _cape(rng)
    rho = 0.2
    M = surface_lumped_mass(mesh, rho)
    N = mesh.n_dofs
    f_ext = M @ np.tile([0.0, 0.0, -9.81], mesh.n_vertices)
    P = IncrementalPotential(E, mesh.X.ravel(), M, external_force=f_ext,
                             mass_damping=2.0 if damped else 0.0,
                             stiffness_damping=0.01 if damped else 0.0,
                             element_mass=surface_element_mass(mesh, rho, springs=E.springs))
    assert P.mass_projection
    P.begin_step(0.02, 0.05 * rng.normal(size=N), 0.05 * rng.normal(size=N),
                 0.01 * rng.normal(size=N))
    u = 0.1 * rng.normal(size=N)
    g = P.gradient(u)
    assert np.linalg.norm(g - _fd_gradient(P.energy, u)) <= GRAD_RTOL * np.linalg.norm(g)
    H = P.hessian(u, project="none").toarray()
    assert np.linalg.norm(H - _fd_hessian(P.gradient, u)) <= HESS_RTOL * np.linalg.norm(H)
    for a in (1e-8, 0.3, 1.0):
        d = rng.normal(size=N)
        exact = P.energy(u + a * d) - P.energy(u)
        assert P.difference(u, d, a) == pytest.approx(exact, rel=1e-6, abs=1e-14)
    assert P.max_step(u, rng.normal(size=N)) == 1.0
    # a large step crumples the cape: the exact Hessian is indefinite, both projections
    # are positive definite
    P.begin_step(0.2, np.zeros(N), np.zeros(N), np.zeros(N))
    u = -0.5 * (mesh.X - mesh.X.mean(axis=0)).ravel()
    assert np.linalg.eigvalsh(P.hessian(u, project="none").toarray()).min() < 0
    for mode in ("mass", "psd"):
        assert np.linalg.eigvalsh(P.hessian(u, project=mode).toarray()).min() > 0


def test_rigid_rig_motion_gives_no_secondary_force(rng):
    mesh, E = _cape(rng)
    M = surface_lumped_mass(mesh, 0.2)
    P = IncrementalPotential(E, mesh.X.ravel(), M)
    X = mesh.X
    u_r = (X @ _rotation([1, 1, 0], 0.8).T + [0.3, 0.0, 1.0] - X).ravel()
    P.begin_step(0.02, u_r, u_r, np.zeros(mesh.n_dofs))  # the body moving with the rig
    g = P.gradient(np.zeros(mesh.n_dofs))
    assert np.abs(g).max() < 1e-12
    P.begin_step(0.02, 1.01 * u_r, u_r, np.zeros(mesh.n_dofs))
    assert np.abs(P.gradient(np.zeros(mesh.n_dofs))).max() > 1e-6  # the check can fail


def test_one_constrained_newton_step_converges(rng):
    mesh, E = _cape(rng)
    rho = 0.2
    M = surface_lumped_mass(mesh, rho)
    N, n = mesh.n_dofs, mesh.n_vertices
    P = IncrementalPotential(E, mesh.X.ravel(), M,
                             external_force=M @ np.tile([0.0, 0.0, -9.81], n),
                             element_mass=surface_element_mass(mesh, rho, springs=E.springs))
    J = np.tile(np.eye(3), (n, 1))  # a translation rig
    constraint = OrthonormalConstraint.from_matrix((M @ J).T)
    kkt = KKTSolver(constraint, make_spd_solver("auto"))
    u_r = np.tile([0.1, 0.0, 0.0], n)
    u_pred = u_r + 0.05 * rng.normal(size=N)  # a jiggle to settle
    P.begin_step(1.0 / 24, u_r, u_pred, np.zeros(N))
    res = newton(P, np.zeros(N), kkt, mesh.diameter, NewtonSettings(tolerance=1e-10))
    assert res.converged, res.reason
    assert all(dE <= 0 for dE in res.decreases) and len(res.decreases) >= 2
    assert constraint.residual(res.x) < 1e-10
    # stationary on the constraint: the gradient lies in the constraint's row space
    g = P.gradient(res.x)
    assert np.linalg.norm(constraint.project(g)) < 1e-8 * np.linalg.norm(P.gradient(np.zeros(N)))
