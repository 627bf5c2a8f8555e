"""``CandidateCache``: a query answered from a reused list holds every pair the toolkit's
own broad phase gives for it (the reuse rule is conservative), and a contact state's
last-step path survives a checkpoint."""

import numpy as np
import pytest

ipctk = pytest.importorskip("ipctk")

from secondary.contact.candidate_cache import CandidateCache
from secondary.contact.pairs import edge_pair, pair_arrays, pair_sets


def _sphere(n=12):
    """A UV sphere of radius 0.1 m and a second one beside it: (V, F)."""
    th, ph = np.meshgrid(np.linspace(0.2, np.pi - 0.2, n), np.linspace(0, 2 * np.pi, n,
                                                                        endpoint=False))
    V = 0.1 * np.c_[np.sin(th).ravel() * np.cos(ph).ravel(),
                    np.sin(th).ravel() * np.sin(ph).ravel(), np.cos(th).ravel()]
    idx = np.arange(n * n).reshape(n, n)  # (phi, theta)
    F = []
    for i in range(n):
        for j in range(n - 1):
            a, b, c, d = idx[i, j], idx[(i + 1) % n, j], idx[(i + 1) % n, j + 1], idx[i, j + 1]
            F += [(a, b, c), (a, c, d)]
    F = np.array(F, dtype=np.int32)
    return np.vstack([V, V + [0.205, 0, 0]]), np.vstack([F, F + len(V)]).astype(np.int32)


def _pairs(cand):
    return ({edge_pair(c) for c in cand.ee_candidates},
            {(c.face_id, c.vertex_id) for c in cand.fv_candidates})


def test_reused_list_holds_the_toolkits_own_pairs():
    V, F = _sphere()
    E = ipctk.edges(F)
    mesh = ipctk.CollisionMesh(np.asfortranarray(V), E, F)
    d_hat = 0.01
    cache = CandidateCache(ipctk, mesh, d_hat)
    rng = np.random.default_rng(3)
    hits = 0
    X = V.copy()
    for _ in range(20):
        step = rng.uniform(-1, 1, V.shape) * rng.choice([1e-4, 1e-3, 3e-3])
        V0, V1 = np.asfortranarray(X), np.asfortranarray(X + step)
        before = cache.hits
        got = _pairs(cache.query(V0, V1, 0.5 * d_hat))
        hits += cache.hits - before
        own = ipctk.Candidates()
        own.build(mesh, V0, V1, 0.5 * d_hat)
        want = _pairs(own)
        assert want[0] <= got[0] and want[1] <= got[1]
        X = X + 0.5 * step
    assert hits > 0 and cache.builds > 0  # both the reuse and the rebuild were exercised


def test_pair_sets_round_trip():
    pairs = (frozenset({(1, 5), (2, 3)}), frozenset({(7, 0)}))
    assert pair_sets(*pair_arrays(pairs)) == pairs
    empty = (frozenset(), frozenset())
    assert pair_sets(*pair_arrays(empty)) == empty
