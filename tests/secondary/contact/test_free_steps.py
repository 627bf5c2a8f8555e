"""A step solved first without the barrier (issue 19's cost): kept only where the contact
term would give the same, and the held start where last frame's secondary motion on this
frame's pose would cross what the body rests on."""

import numpy as np
import pytest

ipctk = pytest.importorskip("ipctk")

from pipeline.demo.bars import affine, material
from secondary.contact import ContactPotential, ContactSettings, ContactSurface
from secondary.solver import Solver

from . import scenes as sc
from .test_contact import _floor_contact, _run_bar

FRAMES = 14


def test_frames_solved_without_the_barrier_are_the_solve_without_contact_bit_for_bit():
    """Until the bar nears the floor, every step after the first is solved free and
    gives the points of the run without contact, bit for bit; the landing's free solve
    (through the floor) is not kept, and no vertex ever goes below the floor."""
    _, plain = _run_bar(frames=FRAMES)
    _, out = _run_bar(_floor_contact, frames=FRAMES)
    free = [res.contact["free_steps"] for _, res in out]
    misses = [res.contact["free_misses"] for _, res in out]
    assert free[0] == 0 and misses[0] == 0  # the first step has no last end to follow
    first_miss = misses.index(1)
    assert first_miss > 2 and all(free[1:first_miss])
    for (x0, r0), (x1, r1) in zip(plain[:first_miss], out[:first_miss]):
        assert np.array_equal(x0, x1) and r0.iterations == r1.iterations
    assert not np.array_equal(plain[first_miss][0], out[first_miss][0])
    for x, res in out:
        assert float(x[:, 1].min()) > sc.FLOOR
        assert res.converged and res.max_energy_change <= 0.0
    assert sum(misses) >= 1 and sum(free) > sum(misses)


def test_a_free_solve_ending_within_reach_of_the_floor_is_not_kept():
    """A solve that ends closer to the floor than ``d_hat`` (its barrier would push) is
    not the solve with contact, whatever its path."""
    b = sc.bar()
    cp = _floor_contact(b)
    cp.set_frame(None)
    X = b.mesh.X.ravel()
    cp.begin_step(1.0, X, np.zeros_like(X))
    u0 = np.zeros_like(X)
    cp.end_step(u0)
    assert cp.may_follow()
    lowest = float(b.mesh.X[:, 1].min())
    near = np.zeros_like(b.mesh.X)
    near[:, 1] = sc.FLOOR + 0.5 * sc.D_HAT - lowest  # the whole bar down, within reach
    assert not cp.follows(near.ravel())
    far = np.zeros_like(b.mesh.X)
    far[:, 1] = sc.FLOOR + 3.0 * sc.D_HAT - lowest
    assert cp.follows(far.ravel())
    assert (cp.stats["free_steps"], cp.stats["free_misses"]) == (1, 1)


def test_the_held_start_keeps_the_surface_where_the_last_step_ended():
    """The held start fits the secondary motion whose surface is the last end's, moved
    by the common translation to the next start's surface; the dofs no surface vertex
    sees keep the next start's."""
    b = sc.bar()
    surf = ContactSurface.from_tet_boundary(b.mesh)
    cp = ContactPotential(surf, ContactSettings(distance=sc.D_HAT))
    cp.set_frame(None)
    X = b.mesh.X.ravel()
    rng = np.random.default_rng(3)
    u_r = 0.01 * rng.standard_normal(X.size)
    cp.begin_step(1.0, X, u_r)
    V_last = np.asfortranarray(cp.positions(0.02 * rng.standard_normal(X.size)))
    u_c = 0.02 * rng.standard_normal(X.size)
    held = cp._held(V_last, u_c)
    dV = cp.positions(u_c) - V_last
    W0 = V_last + 0.5 * dV.max(axis=0) + 0.5 * dV.min(axis=0)
    assert np.max(np.abs(cp.positions(held) - W0)) < 1e-6  # the pull towards u_c
    inner = np.setdiff1d(np.arange(b.mesh.n_vertices), surf.sim_vertices)
    assert len(inner)
    H, U = held.reshape(-1, 3), u_c.reshape(-1, 3)
    assert np.allclose(H[inner], U[inner], rtol=0.0, atol=1e-12)


def _rising_slab_run(frames=10, rise_from=10, rise=0.01):
    """The bar drops onto its own slab (one body, self-contact) and rests on it; from
    frame ``rise_from`` the slab's handle lifts it by ``rise`` a frame into the bar (its
    rig pose stays 2 cm above the slab's until a 2 cm lift)."""
    mesh, J, X0 = sc.bar_and_slab(sc.FLOOR)
    solver = Solver(mesh, material("arap", 1e4, 0.4), J, sc.settings())
    cp = ContactPotential(ContactSurface.from_tet_boundary(mesh),
                          ContactSettings(distance=sc.D_HAT, self_contact=True))
    solver.attach_contact(cp)
    out = []
    for f in range(1, frames + 1):
        up = rise * max(0, f - rise_from + 1)
        u_r = sc.rig_of(J, X0, [affine(), sc.drop(f), affine(), affine(t=(0.0, up, 0.0))])
        res = solver.step(u_r)
        x = (X0 + solver.u).reshape(-1, 3)[cp.surface.sim_vertices]
        out.append((res, cp.intersecting_pairs(np.asfortranarray(x))))
    return out


def test_a_body_pushed_into_what_it_rests_on_takes_the_held_start():
    """Where the rig lifts the slab into the bar resting on it, last frame's secondary
    motion on the new pose puts the bar's flesh into the slab: the held start keeps the
    surface where the last step ended instead (the rig pose's path, cut, would shrink the
    whole body's secondary motion), and no frame intersects."""
    out = _rising_slab_run()
    assert sum(res.contact["start_holds"] for res, _ in out) >= 1
    for res, hits in out:
        assert not hits
        assert res.converged and res.max_energy_change <= 0.0


def test_after_a_dropped_free_solve_the_next_steps_go_straight_to_the_barrier():
    """A drop skips the free solve on the next step, two drops in a row on the next two
    (doubling up to FREE_BACKOFF_MAX), and a kept one ends the back-off."""
    from secondary.contact.steps import FREE_BACKOFF_MAX
    b = sc.bar()
    cp = _floor_contact(b)
    cp.set_frame(None)
    X = b.mesh.X.ravel()
    cp.begin_step(1.0, X, np.zeros_like(X))
    cp.end_step(np.zeros_like(X))
    lowest = float(b.mesh.X[:, 1].min())
    near, far = np.zeros_like(b.mesh.X), np.zeros_like(b.mesh.X)
    near[:, 1] = sc.FLOOR + 0.5 * sc.D_HAT - lowest
    far[:, 1] = sc.FLOOR + 3.0 * sc.D_HAT - lowest

    def skipped():
        n = 0
        while not cp.may_follow():
            n += 1
            assert n <= FREE_BACKOFF_MAX
        return n

    assert skipped() == 0
    assert not cp.follows(near.ravel())
    assert skipped() == 1
    assert not cp.follows(near.ravel())
    assert skipped() == 2
    for _ in range(4):
        assert not cp.follows(near.ravel())
    assert skipped() == FREE_BACKOFF_MAX
    assert cp.follows(far.ravel())
    assert skipped() == 0
