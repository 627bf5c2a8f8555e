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


def test_half_solve_in_blocks_and_metis(rng, monkeypatch):
    """CHOLMOD's half solve of many columns, in blocks, equals the whole solve and gives
    ``W^T W = Q^T H^-1 Q``; a large system is ordered by METIS (when CHOLMOD has it) and
    its KKT step is the same as with AMD's ordering to round-off."""
    if "cholmod" not in available_backends():
        pytest.skip("scikit-sparse (CHOLMOD) is not installed")
    import secondary.linsolve as ls

    N, k = 300, 170  # 170 columns: three blocks of 57
    B = sp.random(N, N, density=0.02, random_state=3)
    H = sp.csc_matrix(B @ B.T + 5.0 * sp.identity(N))
    Q = np.linalg.qr(rng.normal(size=(N, k)))[0]
    s = make_spd_solver("cholmod")
    s.factor(H)
    W = s.half_solve(Q)
    monkeypatch.setattr(ls, "HALF_SOLVE_COLUMNS", 10 ** 6)
    s._permuted = None
    np.testing.assert_allclose(W, s.half_solve(Q), rtol=0, atol=1e-13 * np.abs(W).max())
    np.testing.assert_allclose(W.T @ W, Q.T @ np.linalg.solve(H.toarray(), Q), atol=1e-10)
    assert ls.ordering_for(ls.METIS_MIN_UNKNOWNS - 1) == "default"
    assert ls.ordering_for(ls.METIS_MIN_UNKNOWNS) == "metis"
    g = rng.normal(size=N)
    con = OrthonormalConstraint.from_matrix(rng.normal(size=(4, N)))
    steps = []
    for limit in (10 ** 9, 1):  # AMD, then METIS (or AMD where CHOLMOD lacks it)
        monkeypatch.setattr(ls, "METIS_MIN_UNKNOWNS", limit)
        kkt = KKTSolver(con, make_spd_solver("cholmod"))
        kkt.factor(H)
        steps.append(kkt.solve(g))
    np.testing.assert_allclose(steps[0], steps[1], atol=1e-11 * np.abs(steps[0]).max())
