"""A long step's CCD in pieces (``CCD_PIECE`` mean edge lengths each, in order, up to the
first impact) gives the bound one query over the whole path gives, stays collision-free,
and hands the line search's trials the candidates of the piece they lie on."""

import numpy as np
import pytest
import scipy.sparse as sp

ipctk = pytest.importorskip("ipctk")

import secondary.contact.steps as steps
from secondary.contact import ContactPotential, ContactSettings, ContactSurface

D_HAT = 0.002


def _spheres(gap: float, n=10):
    """Two UV spheres of radius 0.1 m on the x axis, ``gap`` apart: one surface."""
    th, ph = np.meshgrid(np.linspace(0.3, np.pi - 0.3, n),
                         np.linspace(0, 2 * np.pi, n, endpoint=False))
    V = 0.1 * np.c_[np.sin(th).ravel() * np.cos(ph).ravel(),
                    np.sin(th).ravel() * np.sin(ph).ravel(), np.cos(th).ravel()]
    idx = np.arange(n * n).reshape(n, n)
    F = []
    for i in range(n):
        for j in range(n - 1):
            i1 = (i + 1) % n
            a, b, c, d = idx[i, j], idx[i1, j], idx[i1, j + 1], idx[i, j + 1]
            F += [(a, b, c), (a, c, d)]
    F = np.array(F, dtype=np.int32)
    rest = np.vstack([V, V + [0.2 + gap, 0.0, 0.0]])
    surf = ContactSurface(rest=rest, faces=np.vstack([F, F + len(V)]).astype(np.int32),
                          W=sp.identity(len(rest), format="csr"))
    cp = ContactPotential(surf, ContactSettings(distance=D_HAT, self_contact=True))
    cp.set_frame(rest)
    cp.begin_step(1.0, None, None)
    return cp, len(V)


def _step(cp, n_first: int, dx: float) -> np.ndarray:
    """The first sphere moving by ``dx`` along x, the second still."""
    d = np.zeros(cp.S.shape[1])
    d[0:3 * n_first:3] = dx
    return d


@pytest.mark.parametrize("dx", [1.0, 3.0])
def test_pieces_give_the_bound_of_one_query(monkeypatch, dx):
    cp, k = _spheres(gap=0.5)
    u = np.zeros(cp.S.shape[1])
    d = _step(cp, k, dx)
    a = cp.max_step(u, d)
    pieces = cp._segment[3]
    assert len(pieces) > 2  # the path was long against the pieces
    assert pieces[-1][0] <= a / cp._segment[2] <= pieces[-1][1]
    monkeypatch.setattr(steps, "CCD_PIECE", np.inf)
    cp_whole, _ = _spheres(gap=0.5)
    a_whole = cp_whole.max_step(u, d)
    assert len(cp_whole._segment[3]) == 1
    # the spheres meet before the first's foremost vertex passes the second's hindmost
    X = cp.positions(None)
    gap = X[k:, 0].min() - X[:k, 0].max()
    assert 0.0 < a < gap / dx and abs(a - a_whole) <= 1e-3 * a_whole
    for p in (cp, cp_whole):
        V = p.positions(a * d)
        assert not ipctk.has_intersections(p.mesh, V)
        assert p.min_distance(a * d) > 0.0
    # a trial on an earlier piece: the collisions of its own candidates, finite
    assert np.isfinite(cp.difference(u, d, 0.5 * a))


def test_a_free_long_path_is_whole():
    cp, k = _spheres(gap=0.5)
    u = np.zeros(cp.S.shape[1])
    d = _step(cp, k, -2.0)  # away from the other sphere
    assert cp.max_step(u, d) == 1.0
    assert len(cp._segment[3]) > 2


def _next_frame(cp, rest, shift: np.ndarray, u: np.ndarray, monkeypatch) -> tuple:
    """End a step at ``u``, set the next frame's pose to ``rest + shift`` (k, 3) and
    check ``u``'s start there: (start, cut, the swept queries the check made)."""
    cp.end_step(u)
    cp.set_frame(rest + shift)
    cp.begin_step(1.0, None, None)
    calls = []
    path_bound = type(cp)._path_bound
    monkeypatch.setattr(type(cp), "_path_bound",
                        lambda self, *a: calls.append(1) or path_bound(self, *a))
    start, cut = cp.feasible_start(u)
    monkeypatch.undo()
    return start, cut, len(calls)


def test_a_translated_start_needs_no_query(monkeypatch):
    """The body translating between frames: the next start's path is a point (less the
    translation), closer by nothing than the least distance where the step ended, and
    is taken without a swept query; a path that can close that distance is queried."""
    cp, k = _spheres(gap=0.05)
    rest = cp.positions(None).copy()
    u = 1e-3 * np.sin(np.arange(cp.S.shape[1]))
    start, cut, queries = _next_frame(cp, rest, np.array([0.3, -0.1, 0.2]), u, monkeypatch)
    assert queries == 0 and not cut and start is u
    # the first sphere moving 3 cm towards the second (their gap 5 cm): queried
    shift = np.zeros_like(rest)
    shift[:k, 0] = 0.03
    start, cut, queries = _next_frame(cp, rest, shift, u, monkeypatch)
    assert queries == 1 and not cut


@pytest.mark.parametrize("dx", [1e-3, 1.0])
def test_a_touching_start_is_refused_whatever_the_path(dx):
    """A path starting where a pair touches is refused (no bound can be certified from
    there) whether its pieces are short (the pass over pairs that may meet finds the
    pair) or long (the pass that only looks for touching pairs does), and with the
    start's clearance known (the collisions there give it) as without."""
    cp, k = _spheres(gap=0.05)
    V0 = cp.positions(None).copy()
    f = cp.faces[0]  # a face of the first sphere; a vertex of the second on it
    V0[k] = V0[f].mean(axis=0)
    V1 = V0.copy()
    V1[:k, 0] -= dx  # the first sphere moving away: the path itself is free
    reach = steps._reach(V1 - V0)
    assert (reach < 2 * steps.NEAR_TEST_MOVE * cp.mean_edge) == (dx < 0.01)
    for clear in (None, 0.0):
        assert cp._path_bound(np.asfortranarray(V0), np.asfortranarray(V1), [],
                              clear) is None
    # the same path from where no pair touches: bounded, by the same pieces either way
    V0[k] = cp.positions(None)[k]
    V1[k] = V0[k]
    free = [cp._path_bound(np.asfortranarray(V0), np.asfortranarray(V1), [], clear)
            for clear in (None, cp.clearance(np.zeros(cp.S.shape[1])))]
    assert free[0] == free[1] == 1.0


def test_a_start_from_contact_is_stopped_by_its_first_stretch(monkeypatch):
    """Where the last step ended with a pair in contact (closer than d_hat), the start's
    path is first queried over a stretch moving no vertex more than PREFIX_MOVE d_hat:
    a path that closes the contact stops there, without the whole path's query; a path
    that opens it is queried whole after the stretch and continues."""
    cp, k = _spheres(gap=0.05)
    rest = cp.positions(None).copy()
    gap = rest[k:, 0].min() - rest[:k, 0].max()
    u = _step(cp, k, gap - 0.5 * D_HAT)  # the first sphere moved to within d_hat / 2
    assert cp.clearance(u) < D_HAT  # the spheres in contact where the step ends
    spans = []
    path_bound = type(cp)._path_bound

    def recorded(self, A, B, *a):
        spans.append(steps._reach(B - A))
        return path_bound(self, A, B, *a)

    for dx, continues, queries in ((0.03, False, 1), (-0.03, True, 2)):
        shift = np.zeros_like(rest)
        shift[:k, 0] = dx  # the first sphere towards the second, or away
        cp.end_step(u)
        cp.set_frame(rest + shift)
        cp.begin_step(1.0, None, None)
        spans.clear()
        monkeypatch.setattr(type(cp), "_path_bound", recorded)
        assert cp._continues(u) is continues
        monkeypatch.undo()
        assert len(spans) == queries
        assert spans[0] <= 2.000001 * steps.PREFIX_MOVE * D_HAT * (1 + 1e-9)
        cp.set_frame(rest)
        cp.begin_step(1.0, None, None)
