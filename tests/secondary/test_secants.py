"""The secant correction of a kept factorisation (secondary.factor_reuse.SecantCorrection):
the L-BFGS step with the stale Hessian as the initial one, inside Newton."""

import numpy as np
import pytest

from rigs import lbs_jacobian
from secondary import materials as mat
from secondary.factor_reuse import SecantCorrection
from secondary.newton import NewtonSettings
from secondary.solver import Solver, SolverSettings
from tests.secondary.test_solver import _affine, _bar, _rotation


class _DenseKKT:
    """``solve(g, r) = -H0^-1 g``: a kept factorisation without a constraint."""

    def __init__(self, H0):
        self.H0 = H0

    def solve(self, g, r=None):
        return -np.linalg.solve(self.H0, g)


def _spd(rng, n, scale=1.0):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T / n + np.eye(n))


def test_the_corrected_step_satisfies_the_last_secant_equation(rng):
    """BFGS's defining property: the corrected inverse maps the last ``y`` to its ``s``;
    with no pair the step is the kept factorisation's own."""
    n = 12
    H, H0 = _spd(rng, n), _spd(rng, n, 3.0)  # the true Hessian, a stale one
    kkt = _DenseKKT(H0)
    sec = SecantCorrection(memory=4, shortest=1e-12)
    g0 = rng.normal(size=n)
    assert np.allclose(sec.step(kkt, g0, None), kkt.solve(g0))
    x = np.zeros(n)
    for k in range(3):
        g = H @ x - g0  # a quadratic's gradient
        sec.observe(x, g, stale=True)
        x = x + 0.3 * rng.normal(size=n)
    g = H @ x - g0
    sec.observe(x, g, stale=True)
    assert len(sec.pairs) == 3
    s, y, _ = sec.pairs[-1]
    np.testing.assert_allclose(-sec.step(kkt, y, None), s, rtol=1e-10, atol=1e-12)
    # a descent direction whatever the gradient
    for _ in range(5):
        q = rng.normal(size=n)
        assert q @ sec.step(kkt, q, None) < 0


def test_pairs_without_curvature_or_from_a_step_at_round_off_are_skipped(rng):
    n = 6
    sec = SecantCorrection(memory=2, shortest=1e-9)
    x0, g0 = np.zeros(n), rng.normal(size=n)
    sec.observe(x0, g0, stale=True)
    sec.observe(x0 + 1e-12, g0 + 1e-3, stale=True)  # a step below `shortest`
    sec.observe(np.ones(n), g0 - np.ones(n), stale=True)  # s.y < 0: negative curvature
    assert sec.pairs == []
    sec.observe(2 * np.ones(n), g0, stale=True)  # s.y > 0
    sec.observe(3 * np.ones(n), g0 + np.ones(n), stale=False)  # a fresh factorisation
    assert len(sec.pairs) == 1
    for k in range(4, 8):
        sec.observe(k * np.ones(n), g0 + (k - 1) * np.ones(n), stale=True)
    assert len(sec.pairs) == 2  # the memory


@pytest.mark.parametrize("bad", [-1, 1.5, True])
def test_secant_memory_is_validated(bad):
    with pytest.raises(ValueError, match="secant_memory"):
        NewtonSettings(secant_memory=bad)


def test_newton_with_the_correction_gives_the_same_frames_in_fewer_iterations():
    """The bar's far handle twists a little more every frame (ARAP): the elements turn,
    so a factorisation kept from an earlier frame is turned away from the Hessian and its
    plain (chord) steps shrink slowly. The corrected steps reach the same minimiser as a
    fresh factorisation every iteration, to the tolerance, in under half the plain steps'
    iterations with no more factorisations (measured: 133 against 377, one each)."""
    mesh, W = _bar()
    J = lbs_jacobian(mesh.X, W)
    frames = []
    for f in range(16):
        A0 = _affine(np.eye(3), [0, 0, 0])
        A1 = _affine(_rotation([0, 1, 0.3], 0.2 * f), [0, 0.1 * f, 0])
        frames.append(J @ np.stack([A0, A1]).reshape(-1) - mesh.X.ravel())
    runs = {}
    for name, newton in [("fresh", NewtonSettings(reuse_factorization=False)),
                         ("plain", NewtonSettings(secant_memory=0)),
                         ("secant", NewtonSettings())]:
        solver = Solver(mesh, mat.ARAP(k=4e4), J, SolverSettings(time_step=1 / 24,
                                                                  newton=newton))
        res = [solver.step(u_r) for u_r in frames]
        assert all(r.converged for r in res)
        runs[name] = (np.array([r.u_c for r in res]), sum(r.factorizations for r in res),
                      sum(r.iterations for r in res))
    u_fresh = runs["fresh"][0]
    assert np.max(np.abs(u_fresh)) > 1e-3 * mesh.diameter  # it moves
    for name in ("plain", "secant"):
        assert np.max(np.abs(runs[name][0] - u_fresh)) <= 1e-5 * mesh.diameter
    assert runs["secant"][1] <= runs["plain"][1]
    assert runs["secant"][2] < 0.5 * runs["plain"][2]
