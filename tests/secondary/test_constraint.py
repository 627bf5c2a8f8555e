import numpy as np
import pytest
import scipy.sparse as sp

from secondary.constraint import KKTSolver, OrthonormalConstraint, orthonormal_rows
from secondary.linsolve import available_backends, make_spd_solver


def test_orthonormal_basis_spans_badly_scaled_rows(rng):
    N, k = 60, 8
    C = rng.normal(size=(k, N))
    C *= np.logspace(0, -15, k)[:, None]  # rows fifteen orders of magnitude apart
    con = OrthonormalConstraint.from_matrix(C)
    assert con.n_rows == k and con.dropped == 0
    np.testing.assert_allclose(con.Q.T @ con.Q, np.eye(k), atol=1e-12)
    # every row of C, even the tiny ones, lies in span(Q) to its own precision
    for c in C:
        assert np.linalg.norm(c - con.Q @ (con.Q.T @ c)) <= 1e-12 * np.linalg.norm(c)
    u = con.project(rng.normal(size=N))
    for c in C:
        assert abs(c @ u) <= 1e-12 * np.linalg.norm(c) * np.linalg.norm(u)


def test_dependent_and_zero_rows_are_dropped(rng):
    N = 30
    A = rng.normal(size=(3, N))
    C = np.vstack([A, A[0] + 2 * A[1], np.zeros(N)])
    con = OrthonormalConstraint.from_matrix(sp.csr_matrix(C))
    assert con.n_rows == 3 and con.dropped == 2
    u = con.project(rng.normal(size=N))
    assert con.residual(u) < 1e-14
    assert con.residual(np.zeros(N)) == 0.0
    # the subspaces' and the dials' conditions are orthonormalised by the same function
    np.testing.assert_array_equal(orthonormal_rows(C), con.Q)
    assert orthonormal_rows(np.zeros((2, N))).shape == (N, 0)
    assert OrthonormalConstraint.from_matrix(np.zeros((2, N))).C_norm == 0.0


@pytest.mark.parametrize("backend", available_backends())
def test_kkt_step_is_the_constrained_minimiser(rng, backend):
    N, k = 40, 5
    B = rng.normal(size=(N, N))
    H = sp.csr_matrix(B @ B.T + N * np.eye(N))
    g = rng.normal(size=N)
    C = rng.normal(size=(k, N))
    con = OrthonormalConstraint.from_matrix(C)
    kkt = KKTSolver(con, make_spd_solver(backend))
    kkt.factor(H)
    r = rng.normal(size=con.n_rows)
    d = kkt.solve(g, r)
    np.testing.assert_allclose(con.Q.T @ d, -r, atol=1e-12)
    # optimality: H d + g lies in the row space of the constraint
    res = H @ d + g
    assert np.linalg.norm(res - con.Q @ (con.Q.T @ res)) < 1e-10 * np.linalg.norm(g)
    # and it matches a dense KKT solve
    K = np.block([[H.toarray(), con.Q], [con.Q.T, np.zeros((k, k))]])
    ref = np.linalg.solve(K, np.concatenate([-g, -r]))[:N]
    np.testing.assert_allclose(d, ref, atol=1e-10)
