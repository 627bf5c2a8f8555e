"""Contact in the full-space solve (issue 19): the floor, a kinematic collider pushing
into the body, self-contact, a rig that already intersects; each scene's run without
contact shows the penetration, so that these tests can fail."""

import numpy as np
import pytest

ipctk = pytest.importorskip("ipctk")

from secondary.contact import ContactPotential, ContactSettings, ContactSurface, Obstacles
from secondary.solver import Solver
from pipeline.demo.bars import affine, material

from . import scenes as sc

FRAMES = 14


def _floor_contact(b):
    return ContactPotential(ContactSurface.from_tet_boundary(b.mesh),
                            ContactSettings(distance=sc.D_HAT, ground_normal=(0, 1, 0),
                                            ground_height=sc.FLOOR))


def _run_bar(contact_factory=None, frames=FRAMES, obstacle_frame=None):
    b = sc.bar()
    solver = sc.bar_solver(b)
    contact = None
    if contact_factory is not None:
        contact = contact_factory(b)
        solver.attach_contact(contact)
    out = []
    for f in range(1, frames + 1):
        if contact is not None and obstacle_frame is not None:
            contact.set_frame(None, obstacle_frame(f))
        u_r = b.rig(affine(), sc.drop(f), affine())
        res = solver.step(u_r)
        out.append((b.mesh.X + solver.u.reshape(-1, 3), res))
    return b, out


def test_floor_without_contact_dips_below_it():
    _, out = _run_bar()
    lowest = min(float(x[:, 1].min()) for x, _ in out)
    assert lowest < sc.FLOOR - 0.02


def test_floor_stops_every_vertex_above_it_and_every_step_descends():
    _, out = _run_bar(_floor_contact)
    for x, res in out:
        assert float(x[:, 1].min()) > sc.FLOOR
        assert res.converged
        assert res.max_energy_change <= 0.0
        assert res.contact["min_distance"] > 0.0
    assert max(res.contact["active_pairs"] for _, res in out) > 0
    assert sum(res.contact["ccd_cuts"] for _, res in out) > 0


def _slab_obstacle(top_of_frame):
    V, F = sc.slab_surface(0.0)

    def factory(b):
        return ContactPotential(ContactSurface.from_tet_boundary(b.mesh),
                                ContactSettings(distance=sc.D_HAT),
                                obstacles=Obstacles(F, len(V)))

    def frame(f):
        return V + np.array([0.0, top_of_frame(f), 0.0])
    return factory, frame, (V, F)


def _body_obstacle_intersections(b, x, V, F):
    """Intersecting edge-triangle pairs between the bar's boundary and the slab."""
    surf = ContactSurface.from_tet_boundary(b.mesh)
    cp = ContactPotential(surf, ContactSettings(distance=sc.D_HAT),
                          obstacles=Obstacles(F, len(V)))
    P = np.vstack([x[surf.sim_vertices], V])
    return cp.intersecting_pairs(P)


def _rising(f):
    """The slab rises from far below to 2 cm under the rig's lowest point, then holds."""
    s = min(f * sc.DT / 0.3, 1.0)
    return -1.6 + (sc.FLOOR + 1.6) * s


def test_kinematic_collider_pushing_into_the_body():
    factory, frame, (V, F) = _slab_obstacle(_rising)
    b, out0 = _run_bar()
    hits0 = [len(_body_obstacle_intersections(b, x, frame(f + 1), F))
             for f, (x, _) in enumerate(out0)]
    assert max(hits0) > 0  # without contact the flesh passes into the slab
    b, out = _run_bar(factory, obstacle_frame=frame)
    for f, (x, res) in enumerate(out):
        assert _body_obstacle_intersections(b, x, frame(f + 1), F) == []
        assert res.converged and res.max_energy_change <= 0.0
    assert max(res.contact["active_pairs"] for _, res in out) > 0


def _self_run(contact: bool, top: float, frames=FRAMES, self_contact=True, offset=(0.0, 0.0)):
    mesh, J, X0 = sc.bar_and_slab(top, offset)
    solver = Solver(mesh, material("arap", 1e4, 0.4), J, sc.settings())
    cp = None
    if contact:
        cp = ContactPotential(ContactSurface.from_tet_boundary(mesh),
                              ContactSettings(distance=sc.D_HAT, self_contact=self_contact))
        solver.attach_contact(cp)
    check = ContactPotential(ContactSurface.from_tet_boundary(mesh),
                             ContactSettings(distance=sc.D_HAT, self_contact=True))
    out = []
    for f in range(1, frames + 1):
        u_r = sc.rig_of(J, X0, [affine(), sc.drop(f), affine(), affine()])
        res = solver.step(u_r)
        sv = check.surface.sim_vertices
        x = (X0 + solver.u).reshape(-1, 3)[sv]
        xr = (X0 + u_r).reshape(-1, 3)[sv]
        out.append((set(check.intersecting_pairs(np.asfortranarray(x))),
                    set(check.intersecting_pairs(np.asfortranarray(xr))), res, xr, check))
    return out


def test_self_contact_between_distant_parts():
    out0 = _self_run(False, sc.FLOOR)
    assert any(hits for hits, *_ in out0)  # the bar passes into its own slab
    for hits, rig_hits, res, _, _ in _self_run(True, sc.FLOOR):
        assert not rig_hits and not hits
        assert res.converged and res.max_energy_change <= 0.0


def test_a_rig_that_already_intersects_runs_reports_and_adds_no_intersection():
    top = -0.25 - sc.DROP + 0.05  # the rig pushes the bar 5 cm into the slab
    # off-centre: no edge of the rig's pose lies exactly on another (the next test)
    out = _self_run(True, top, offset=(0.013, 0.021))
    assert any(rig_hits for _, rig_hits, *_ in out)
    for hits, rig_hits, res, *_ in out:
        assert not (hits - rig_hits)  # no intersecting pair the rig-only motion lacks
        assert np.all(np.isfinite(res.u_c)) and res.converged
    assert max(res.contact["excluded"] for _, _, res, *_ in out) > 0


def _edge_triangle_distance(V, e, f):
    a, b = V[e]
    p, q, r = V[f]
    d = [ipctk.edge_edge_distance(a, b, *V[[f[i], f[(i + 1) % 3]]]) for i in range(3)]
    d += [ipctk.point_triangle_distance(x, p, q, r) for x in (a, b)]
    return float(np.sqrt(min(d)))


def test_a_rig_whose_edges_lie_on_each_other_runs_and_intersects_only_there():
    """Centred, the rig's pose puts the bar's middle edges exactly through the slab's
    diagonals (distances of 1e-16 m). Tight Inclusion never finished a query from there
    (24 GB for one edge-edge pair): those pairs are excluded for the step, and the only
    pairs that intersect anew are the ones through them (an edge through a shared edge of
    two triangles, which the toolkit's test counts in neither at the rig's pose)."""
    top = -0.25 - sc.DROP + 0.05
    out = _self_run(True, top)
    for hits, rig_hits, res, xr, check in out:
        assert np.all(np.isfinite(res.u_c)) and res.converged
        for e, f in hits - rig_hits:
            assert _edge_triangle_distance(xr, check.edges[e], check.faces[f]) < 1e-12
    assert max(res.contact["excluded"] for _, _, res, *_ in out) > 0


def test_contact_that_never_touches_gives_the_same_bits_as_none():
    far = lambda b: ContactPotential(ContactSurface.from_tet_boundary(b.mesh),  # noqa: E731
                                     ContactSettings(distance=sc.D_HAT, ground_normal=(0, 1, 0),
                                                     ground_height=-50.0))
    _, plain = _run_bar(frames=6)
    _, touched = _run_bar(far, frames=6)
    for (x0, r0), (x1, r1) in zip(plain, touched):
        assert np.array_equal(x0, x1) and r0.iterations == r1.iterations


def test_self_contact_gives_the_same_bits_run_after_run():
    """The toolkit's parallel loops order their results differently from run to run on
    more than one thread (and the barrier's sums with them): contact runs it on one, so
    that a shot repeated (or resumed) gives the same points, whatever threads the
    toolkit was given before. Three runs of the self-contact scene on two threads gave
    three different results."""
    ipctk.set_num_threads(2)
    runs = [[res.u_c for _, _, res, _, _ in _self_run(True, sc.FLOOR, frames=8)]
            for _ in range(3)]
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            assert np.array_equal(a, b)


def test_a_rig_pressing_the_body_on_the_ground_converges_and_reports_the_constraints_share():
    """One affine handle lowers the whole bar to 0.1 mm above the ground (momentum
    leaking off): the barrier's push is mostly one the rig could answer, which the
    constraint forbids the secondary motion; Newton still converges (the flesh lifts the
    bottom), and the report's share is the part of the push the constraint's rows take
    (measured here by a least-squares fit of the push by those rows themselves)."""
    from rigs import lbs_jacobian
    b = sc.bar()
    X = b.mesh.X
    J = lbs_jacobian(X, np.ones((len(X), 1)))
    solver = Solver(b.mesh, material("arap", 1e5, 0.4), J, sc.settings())
    floor = float(X[:, 1].min()) - sc.DROP - 1e-4
    contact = ContactPotential(ContactSurface.from_tet_boundary(b.mesh),
                               ContactSettings(distance=sc.D_HAT, ground_normal=(0, 1, 0),
                                               ground_height=floor))
    solver.attach_contact(contact)
    C = solver.constraint.C
    C = np.asarray(C.todense() if hasattr(C, "todense") else C)
    shares = []
    for f in range(1, 12):
        res = solver.step(J @ sc.drop(f).reshape(-1) - X.ravel())
        assert res.converged and res.iterations <= 40
        lowest = float((X + solver.u.reshape(-1, 3))[:, 1].min())
        assert lowest > floor
        share = res.contact["constrained_share"]
        if not res.contact["active_pairs"]:
            assert share is None
            continue
        g = contact.unit_gradient(solver.u_c)
        lam = np.linalg.lstsq(C.T, g, rcond=None)[0]
        assert share == pytest.approx(np.linalg.norm(C.T @ lam) / np.linalg.norm(g), abs=1e-9)
        shares.append(share)
    assert len(shares) >= 4 and min(shares) > 0.5
