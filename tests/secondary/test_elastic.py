"""Assembled energies against finite differences, on a small mesh with inverted tets."""

import numpy as np
import pytest

from secondary import materials as mat
from secondary.elastic import ElasticEnergy
from secondary.incremental_potential import IncrementalPotential
from secondary.mass import consistent_mass, lumped_mass
from secondary.tetmesh import TetMesh
from tests.conftest import box_tets

GRAD_RTOL = 1e-6
HESS_RTOL = 1e-5

MATERIALS = {
    "linear": mat.Linear(mu=3.0e4, lam=5.0e4),
    "arap": mat.ARAP(k=6.0e4),
    "corotated": mat.FixedCorotated(mu=3.0e4, lam=5.0e4),
    "neohookean": mat.StableNeoHookean(mu=3.0e4, lam=5.0e4),
}


def _deformed(rng, X, amount=0.15, invert=True):
    x = X + amount * rng.normal(size=X.shape)
    if invert:  # push one vertex through the opposite face of its tets
        x[0] = X[0] + np.array([0.6, 0.6, 0.6])
    return x


def _fd_gradient(f, x, eps):
    g = np.empty_like(x)
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = eps
        g[i] = (f(x + e) - f(x - e)) / (2 * eps)
    return g


@pytest.mark.parametrize("name", MATERIALS)
def test_elastic_gradient_and_hessian_match_finite_differences(rng, name):
    X, T = box_tets(2, 1, 1, size=(1.0, 0.5, 0.5))
    E = ElasticEnergy(TetMesh(X, T), MATERIALS[name])
    x = _deformed(rng, X).ravel()
    if name != "linear":
        assert len(E.inverted(x)) > 0  # the test covers inverted elements
    eps = 1e-6
    g = E.gradient(x)
    g_fd = _fd_gradient(E.energy, x, eps)
    assert np.linalg.norm(g - g_fd) <= GRAD_RTOL * np.linalg.norm(g)
    H = E.hessian(x, project=False).toarray()
    H_fd = np.column_stack([(E.gradient(x + eps * e) - E.gradient(x - eps * e)) / (2 * eps)
                            for e in np.eye(len(x))])
    assert np.linalg.norm(H - H_fd) <= HESS_RTOL * np.linalg.norm(H)
    Hp = E.hessian(x, project=True).toarray()
    np.testing.assert_allclose(Hp, Hp.T, atol=1e-9 * np.abs(Hp).max())
    assert np.linalg.eigvalsh(Hp).min() >= -1e-9 * np.abs(Hp).max()


@pytest.mark.parametrize("name", MATERIALS)
def test_rest_state_has_zero_energy_and_gradient(name):
    X, T = box_tets(2, 2, 1)
    E = ElasticEnergy(TetMesh(X, T), MATERIALS[name])
    assert abs(E.energy(X.ravel())) < 1e-9
    np.testing.assert_allclose(E.gradient(X.ravel()), 0.0, atol=1e-8)
    if name != "linear":  # rotation invariance
        c, s = np.cos(0.7), np.sin(0.7)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, c, s], [0, -s, c]])
        x = (X @ R.T + [1.0, -2.0, 0.5]).ravel()
        assert abs(E.energy(x)) < 1e-7
        np.testing.assert_allclose(E.gradient(x), 0.0, atol=1e-6)


@pytest.mark.parametrize("mass", ["lumped", "consistent"])
@pytest.mark.parametrize("damped", [False, True])
def test_incremental_potential_derivatives_and_difference(rng, mass, damped):
    X, T = box_tets(2, 1, 1, size=(1.0, 0.5, 0.5))
    mesh = TetMesh(X, T)
    E = ElasticEnergy(mesh, MATERIALS["neohookean"])
    M = (lumped_mass if mass == "lumped" else consistent_mass)(mesh, 1000.0)
    g = M @ np.tile([0.0, -9.81, 0.0], mesh.n_vertices)
    P = IncrementalPotential(E, X.ravel(), M, external_force=g,
                             mass_damping=2.0 if damped else 0.0,
                             stiffness_damping=0.01 if damped else 0.0)
    N = mesh.n_dofs
    P.begin_step(0.02, 0.05 * rng.normal(size=N), 0.05 * rng.normal(size=N),
                 0.01 * rng.normal(size=N))
    u = 0.1 * rng.normal(size=N)
    eps = 1e-6
    gr = P.gradient(u)
    g_fd = _fd_gradient(P.energy, u, eps)
    assert np.linalg.norm(gr - g_fd) <= GRAD_RTOL * np.linalg.norm(gr)
    H = P.hessian(u, project=False).toarray()
    H_fd = np.column_stack([(P.gradient(u + eps * e) - P.gradient(u - eps * e)) / (2 * eps)
                            for e in np.eye(N)])
    assert np.linalg.norm(H - H_fd) <= HESS_RTOL * np.linalg.norm(H)
    d = rng.normal(size=N)
    for a in (1e-8, 0.3, 1.0):
        exact = P.energy(u + a * d) - P.energy(u)
        assert P.difference(u, d, a) == pytest.approx(exact, rel=1e-6, abs=1e-12)


def test_max_feasible_step_prevents_inversion(rng):
    X, T = box_tets(1, 1, 1)
    E = ElasticEnergy(TetMesh(X, T), MATERIALS["neohookean"])
    dx = np.zeros_like(X)
    dx[0] = [2.0, 2.0, 2.0]  # the full step drives vertex 0 through its tets
    a = E.max_feasible_step(X.ravel(), dx.ravel())
    assert 0 < a < 1
    assert len(E.inverted(X.ravel() + 2 * dx.ravel())) > 0
    assert len(E.inverted(X.ravel() + a * dx.ravel())) == 0
    assert E.max_feasible_step(X.ravel(), 1e-3 * rng.normal(size=X.size)) == 1.0
