"""The contact term's derivatives through the energy interface, by finite differences,
at a state where barrier pairs (the ground and an obstacle) are active; and the rest of
the contact plumbing: a missing extra, a changed Hessian pattern, checkpoints."""

import numpy as np
import pytest
import scipy.sparse as sp

ipctk = pytest.importorskip("ipctk")

from pipeline.demo.bars import affine
from secondary.contact import ContactPotential, ContactSettings, ContactSurface, Obstacles
from secondary.linsolve import available_backends, make_spd_solver

from . import scenes as sc

FD_RTOL = 1e-5   # central differences of a smooth barrier at eps = 1e-7 m


def _active_state(frames=14):
    """A bar on the floor with a slab under it, stepped until pairs are active; the
    potential of its last step and its ``u_c``."""
    b = sc.bar()
    solver = sc.bar_solver(b)
    V, F = sc.slab_surface(sc.FLOOR + 0.004)
    V = V + np.array([0.0, 0.0, 0.0])
    cp = ContactPotential(ContactSurface.from_tet_boundary(b.mesh),
                          ContactSettings(distance=sc.D_HAT, ground_normal=(0, 1, 0),
                                          ground_height=sc.FLOOR - 0.002),
                          obstacles=Obstacles(F, len(V)))
    solver.attach_contact(cp)
    for f in range(1, frames + 1):
        cp.set_frame(None, V)
        solver.step(b.rig(affine(), sc.drop(f), affine()))
        if cp.active_pairs(solver.u_c) > 0:
            break
    return solver, cp


def test_gradient_and_hessian_match_finite_differences_where_pairs_are_active():
    solver, cp = _active_state()
    P, u = solver.potential, solver.u_c.copy()
    assert cp.active_pairs(u) > 0
    rng = np.random.default_rng(0)
    eps = 1e-7
    g = P.gradient(u)
    gc = cp.gradient(u)
    Hc = cp.hessian(u, project=False)
    assert np.abs(gc).max() > 0
    for _ in range(3):
        d = rng.standard_normal(u.shape)
        d /= np.abs(d).max()
        fd = (P.energy(u + eps * d) - P.energy(u - eps * d)) / (2 * eps)
        assert fd == pytest.approx(g @ d, rel=FD_RTOL, abs=1e-9 * np.abs(g).sum())
        fdc = (cp.energy(u + eps * d) - cp.energy(u - eps * d)) / (2 * eps)
        assert fdc == pytest.approx(gc @ d, rel=FD_RTOL)
        hd = (cp.gradient(u + eps * d) - cp.gradient(u - eps * d)) / (2 * eps)
        assert np.linalg.norm(hd - Hc @ d) <= 1e-4 * np.linalg.norm(Hc @ d)
        # the difference the line search uses is the difference of the energies
        dE = P.difference(u, d, 1e-3)
        assert dE == pytest.approx(P.energy(u + 1e-3 * d) - P.energy(u), rel=1e-6, abs=1e-12)
    # the projected Hessian the solve uses is positive semi-definite
    Hp = cp.hessian(u, project=True).toarray()
    assert np.linalg.eigvalsh(0.5 * (Hp + Hp.T)).min() >= -1e-8 * np.abs(Hp).max()


def test_a_missing_toolkit_names_the_extra(monkeypatch):
    import builtins

    from secondary.contact import deps

    real = builtins.__import__

    def no_ipctk(name, *a, **k):
        if name == "ipctk":
            raise ImportError("No module named 'ipctk'")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ipctk)
    with pytest.raises(ImportError, match=r"secondary\[contact\]"):
        deps.require_ipctk()


@pytest.mark.parametrize("backend", available_backends())
def test_a_new_pattern_with_the_same_count_is_analysed_afresh(backend):
    n = 6
    A = sp.diags([4.0] * n) + sp.csr_matrix(([1.0, 1.0], ([0, 1], [1, 0])), shape=(n, n))
    B = sp.diags([4.0] * n) + sp.csr_matrix(([1.0, 1.0], ([2, 5], [5, 2])), shape=(n, n))
    assert A.nnz == B.nnz
    s = make_spd_solver(backend)
    b = np.arange(1.0, n + 1)
    s.factor(A)
    assert np.allclose(A @ s.solve(b), b)
    s.factor(B)
    assert np.allclose(B @ s.solve(b), b)


@pytest.mark.parametrize("save_at", [3, 6])
def test_a_checkpoint_keeps_the_barrier_stiffness_and_resumes_bit_for_bit(save_at):
    """Saved at frame 3 the bar is in the air (its next step solved free: the state
    says the last step ended clear), at 6 on the floor."""
    def run(save_at=None, state=None, start=1, frames=9):
        b = sc.bar()
        solver = sc.bar_solver(b)
        cp = ContactPotential(ContactSurface.from_tet_boundary(b.mesh),
                              ContactSettings(distance=sc.D_HAT, ground_normal=(0, 1, 0),
                                              ground_height=sc.FLOOR))
        solver.attach_contact(cp)
        if state is not None:
            solver.set_state(state)
        out, saved = [], None
        for f in range(start, frames + 1):
            out.append(solver.step(b.rig(affine(), sc.drop(f), affine())).u_c)
            if f == save_at:
                saved = solver.get_state()
                solver.drop_factorization()
        return out, saved

    whole, saved = run(save_at=save_at)
    assert float(saved["contact_kappa"]) > 0
    assert bool(saved["contact_last_free"]) == (save_at == 3)
    resumed, _ = run(state=saved, start=save_at + 1)
    for a, b in zip(whole[save_at:], resumed):
        assert np.array_equal(a, b)
