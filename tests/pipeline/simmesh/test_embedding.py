"""Embedding render points in tets: inside, outside (nearest tet), and the matrices."""

from __future__ import annotations

import numpy as np
import trimesh

from pipeline.simmesh import Embedding, embed, orient_tets, voxel_tet_mesh
from pipeline.simmesh.embedding import point_tet_distance
from tests.pipeline.simmesh.helpers import EMBED_TOL


def brute_nearest_distance(X, T, p):
    C = X[T]
    d = point_tet_distance(np.repeat(p[None], len(T), axis=0), C)
    return d.min()


def test_embed_outside_points_extrapolate_the_nearest_tet():
    s = trimesh.creation.icosphere(subdivisions=2)
    X, T = voxel_tet_mesh(s.vertices, s.faces, 6)
    rng = np.random.default_rng(0)
    d = rng.normal(size=(60, 3))
    P = 1.6 * d / np.linalg.norm(d, axis=1, keepdims=True)
    emb = embed(X, T, P)
    assert np.all(emb.outside)
    scale = np.ptp(X, axis=0).max()
    assert np.abs(emb.matrix @ X - P).max() < EMBED_TOL * scale
    assert emb.bary.min() < 0
    for i in range(len(P)):
        assert np.isclose(emb.distance[i], brute_nearest_distance(X, T, P[i]), atol=1e-12)


def test_embed_random_tets_inside():
    rng = np.random.default_rng(3)
    box = trimesh.creation.box(extents=(1.0, 2.0, 0.5))
    X, T = voxel_tet_mesh(box.vertices, box.faces, 7)
    X = X + rng.uniform(-0.02, 0.02, size=X.shape)  # irregular tets
    T = orient_tets(X, T)
    t = rng.integers(0, len(T), size=400)
    b = rng.dirichlet(np.ones(4), size=400)
    P = np.einsum("ki,kij->kj", b, X[T[t]])
    emb = embed(X, T, P)
    assert np.all(emb.distance == 0)
    assert emb.bary.min() >= -1e-10 and emb.bary.max() <= 1 + 1e-10
    assert np.abs(emb.matrix @ X - P).max() < EMBED_TOL * 2.0


def test_embedding_matrices():
    s = trimesh.creation.icosphere(subdivisions=2)
    X, T = voxel_tet_mesh(s.vertices, s.faces, 5)
    emb = embed(X, T, s.vertices)
    assert isinstance(emb, Embedding)
    r, n = len(s.vertices), len(X)
    assert emb.matrix.shape == (r, n) and emb.matrix.format == "csr"
    assert emb.tet.shape == (r,) and emb.bary.shape == (r, 4)
    assert np.all(np.diff(emb.matrix.indptr) == 4)
    D = emb.dof_matrix()
    assert D.shape == (3 * r, 3 * n) and D.format == "csr"
    u = np.random.default_rng(1).normal(size=(n, 3))
    assert np.allclose(D @ u.ravel(), (emb.matrix @ u).ravel(), atol=1e-14)


# --------------------------------------------------------------------------------------
# weights
# --------------------------------------------------------------------------------------
