"""The guards before the toolkit's CCD (issue 19's 24 GB query): a non-finite step and a
start where a pair touches are refused (step 0), an absurd step is measured over a
bounded length; each counted."""

import numpy as np
import pytest
import scipy.sparse as sp

ipctk = pytest.importorskip("ipctk")

from secondary.contact import ContactPotential, ContactSettings, ContactSurface
from secondary.contact.potential import MAX_SWEEP

D_HAT = 0.01


def _potential(z: float):
    """Two triangles of one surface: one in the plane y = 0, one standing on its lowest
    edge at height ``z`` (at 0 that edge lies across the first's diagonal and in its
    plane: pairs at a distance of 0)."""
    rest = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0],
                     [0.2, z, 0.2], [0.6, z, 0.6], [0.4, z + 1.0, 0.4]])
    surf = ContactSurface(rest=rest, faces=np.array([[0, 1, 2], [3, 4, 5]], dtype=np.int32),
                          W=sp.identity(6, format="csr"))
    cp = ContactPotential(surf, ContactSettings(distance=D_HAT, self_contact=True))
    cp.set_frame(rest)
    cp.begin_step(1.0, None, None)
    return cp


def test_a_non_finite_step_is_refused_before_the_toolkit():
    cp = _potential(0.5)
    u = np.zeros(cp.S.shape[1])
    d = np.full_like(u, np.nan)
    assert cp.max_step(u, d) == 0.0
    assert cp.stats["ccd_refused"] == 1


def test_an_absurd_step_is_measured_over_a_bounded_sweep():
    cp = _potential(0.5)
    u = np.zeros(cp.S.shape[1])
    d = np.zeros_like(u)
    d[1::3] = 1e12  # every vertex flies up together: nothing collides
    a = cp.max_step(u, d)
    assert cp.stats["ccd_clipped"] == 1
    assert 0.0 < a <= MAX_SWEEP * cp.size / 1e12 * (1 + 1e-12)


def test_a_start_where_a_pair_touches_is_refused():
    cp = _potential(0.5)
    u = np.zeros(cp.S.shape[1])
    # move the standing triangle down so that its lowest edge lies across the diagonal
    # of the other (an edge-edge distance of 0): no CCD can start from there
    u_touch = np.zeros_like(u)
    u_touch[[10, 13]] = -0.5
    d = np.zeros_like(u)
    d[1::3] = 0.1
    assert cp.max_step(u_touch, d) == 0.0
    assert cp.stats["ccd_refused"] == 1
    assert cp.max_step(u, d) == 1.0  # from apart, the same step is free


def test_a_rig_pose_where_a_pair_touches_excludes_it_and_the_rest_is_free():
    cp = _potential(0.0)
    assert cp.stats["excluded"] >= 1
    u = np.zeros(cp.S.shape[1])
    d = np.zeros_like(u)
    d[1::3] = 0.1
    assert cp.max_step(u, d) == 1.0
    assert cp.stats["ccd_refused"] == 0


@pytest.mark.parametrize("gap, move", [(0.4 * D_HAT, 0.1 * D_HAT), (0.4 * D_HAT, 0.3 * D_HAT),
                                       (0.3, 0.2 * D_HAT), (0.3, 0.6 * D_HAT)])
def test_a_step_too_short_to_close_any_gap_skips_the_broad_phase_and_ccd(gap, move):
    """A step whose longest vertex move is under half the least distance of the pairs
    active at its start (or of d_hat, none being active) needs no CCD: it gets the step
    CCD gives, without a swept query. The standing triangle (0.3 above the other at rest)
    is lowered to ``gap`` above it, then steps down by ``move``."""
    cp = _potential(0.3)
    u = np.zeros(cp.S.shape[1])
    u[[10, 13, 16]] = gap - 0.3
    d = np.zeros_like(u)
    d[[10, 13, 16]] = -move
    cp.active_pairs(u)  # the collisions at the iterate, as Newton's gradient builds them
    queries = []
    query = cp._broad.query
    cp._broad.query = lambda *a: queries.append(a) or query(*a)
    a = cp.max_step(u, d)
    assert (not queries) == (2 * move < min(gap, D_HAT))
    cp._clear_of = lambda *_: False  # the same step through the swept broad phase and CCD
    assert cp.max_step(u, d) == a == 1.0
    assert queries


def test_a_translated_rig_pose_keeps_its_exclusions_without_a_query(monkeypatch):
    """The exclusion rule at a rig pose that is the last one translated (and moved by
    less than its least distance) finds what it found there, none, without its broad
    phase; a pose that brings a pair to touch is queried and excludes the pair."""
    cp = _potential(0.5)
    rest = cp.positions(None).copy()
    queries = []
    candidates = cp._candidates
    monkeypatch.setattr(cp, "_candidates", lambda *a: queries.append(1) or candidates(*a))
    for shift in ([0.3, -2.0, 1.0], [0.0, 5.0, 0.0]):
        cp.set_frame(rest + shift)
        cp.begin_step(1.0, None, None)
        assert not queries and cp._excluded == (frozenset(), frozenset())
    touching = rest.copy()
    touching[3:, 1] -= 0.5  # the standing triangle's lowest edge on the other's diagonal
    cp.set_frame(touching + [0.0, 5.0, 0.0])
    cp.begin_step(1.0, None, None)
    assert queries and cp.stats["excluded"] >= 1 and len(cp._excluded[0]) >= 1
