"""Two rules of Newton's that hold only where the energy has a contact term
(``secondary/newton.py``), on small energies whose steps are known in closed form:

- a direction that is not a descent one (an iterate off the constraint whose return onto
  it raises the energy more than the descent lowers it) gets no line search: a kept
  factorisation is refreshed, a fresh one's iterate is where the solve stops;
- a projected Hessian's step taken whole keeps its factorisation even when it is longer
  than the step before (the iterates leaving a saddle the projection cannot see).

Without a contact term both behave as before, bit for bit (no contact, no contact cost).
"""

import numpy as np
import scipy.sparse as sp

from secondary.constraint import KKTSolver, OrthonormalConstraint
from secondary.linsolve import make_spd_solver
from secondary.newton import NewtonSettings, newton


class _Energy:
    """``E(x) = sum_i w(x_i) + c.x`` per dof, with ``w`` a quadratic or a double well;
    ``contact``: a stand-in for the contact term (only its presence is read here)."""

    def __init__(self, c, well=False, contact=False):
        self.c = np.asarray(c, dtype=float)
        self.well = well
        self.contact = object() if contact else None
        self.differences = 0

    def energy(self, x):
        w = -0.5 * x * x + 0.25 * x ** 4 if self.well else 0.5 * x * x
        return float(np.sum(w) + self.c @ x)

    def gradient(self, x):
        return (-x + x ** 3 if self.well else x) + self.c

    def hessian(self, x, project="psd"):
        h = -1.0 + 3.0 * x * x if self.well else np.ones_like(x)
        if project != "none":
            h = np.maximum(np.abs(h), 1e-3)  # the projection: curvature kept positive
        return sp.csc_matrix(sp.diags(h))

    def difference(self, x, d, a):
        self.differences += 1
        return self.energy(x + a * d) - self.energy(x)

    def collision_free_step(self, x, d):
        return 1.0


def _kkt(n, rows):
    C = np.zeros((len(rows), n))
    for k, i in enumerate(rows):
        C[k, i] = 1.0
    return KKTSolver(OrthonormalConstraint.from_matrix(C), make_spd_solver())


def test_a_direction_that_climbs_gets_no_line_search_with_contact():
    # x0 is off the constraint x_0 = 0; returning onto it raises the energy by far more
    # than the descent along x_1 lowers it: g.d = 4 - 1e-6 > 0
    x0 = np.array([1.0, 1e-3])
    for contact in (False, True):
        problem = _Energy(c=[-5.0, 0.0], contact=contact)
        kkt = _kkt(2, [0])
        g = problem.gradient(x0)
        kkt.factor(problem.hessian(x0, "none"))
        d = kkt.solve(g, kkt.constraint.Q.T @ x0)
        assert g @ d > 0.0  # the case in question
        res = newton(problem, x0, kkt, 1.0, NewtonSettings(reuse_factorization=False))
        if contact:
            assert problem.differences == 0
            assert res.converged and res.iterations == 1 and not res.alphas
        else:  # the line search halves down to its floor first
            assert problem.differences > 20


def test_a_kept_factorisation_is_refreshed_not_searched_on_a_climbing_direction():
    x0 = np.array([1.0, 1e-3])
    problem = _Energy(c=[-5.0, 0.0], contact=True)
    kkt = _kkt(2, [0])
    kkt.factor(problem.hessian(x0, "none"))  # a factorisation from an earlier solve
    res = newton(problem, x0, kkt, 1.0, NewtonSettings())
    assert problem.differences == 0
    assert res.factorizations == 1 and res.iterations == 2 and res.converged


def test_a_projected_step_taken_whole_keeps_its_factorisation_with_contact():
    # near the top of a double well the projected curvature (|h|) is positive where the
    # true one is negative: each step roughly doubles the distance from the top, taken
    # whole, until the well's bottom at 1
    x0 = np.array([0.01])
    runs = {}
    for contact in (False, True):
        problem = _Energy(c=[0.0], well=True, contact=contact)
        settings = NewtonSettings(projection="always", tolerance=1e-8)
        runs[contact] = newton(problem, x0, _kkt(1, []), 1.0, settings)
    for res in runs.values():
        assert res.converged and abs(res.x[0] - 1.0) < 1e-6
        assert all(dE <= 0.0 for dE in res.decreases)
    # without contact every growing step asks for a fresh factorisation
    assert runs[True].factorizations < runs[False].factorizations
