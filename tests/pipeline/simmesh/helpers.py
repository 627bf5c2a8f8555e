"""Shared checks of the sim-mesh tests: conforming lattices and exact embeddings."""

from __future__ import annotations

import math

import numpy as np

from pipeline.simmesh import embed, signed_volumes

#: Reproduction of embedded points, relative to the mesh size.
EMBED_TOL = 1e-12


def face_counts(T):
    """Sorted triangle keys of all tet faces and how many tets share each."""
    F = T[:, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].reshape(-1, 3)
    keys, counts = np.unique(np.sort(F, axis=1), axis=0, return_counts=True)
    return keys, counts


def exposed_cell_faces(cells):
    """Number of cell faces not shared with another kept cell."""
    s = {tuple(c) for c in cells.tolist()}
    n = 0
    for c in cells.tolist():
        for ax in range(3):
            for d in (-1, 1):
                nb = list(c)
                nb[ax] += d
                n += tuple(nb) not in s
    return n


def assert_good_lattice(X, T, cells):
    vol = signed_volumes(X, T)
    assert np.all(vol > 0), "every tet positively oriented"
    assert np.allclose(vol, vol[0]), "all Kuhn tets of a uniform lattice have one volume"
    keys, counts = face_counts(T)
    assert counts.max() == 2, "no face is shared by more than two tets"
    # conforming: the only unshared faces are the halves of exposed cell faces
    assert np.count_nonzero(counts == 1) == 2 * exposed_cell_faces(cells)
    assert len(np.unique(T)) == len(X), "no unused vertices"


def assert_embedded(X, T, points, inside=True):
    emb = embed(X, T, points)
    scale = np.ptp(X, axis=0).max()
    err = np.abs(emb.matrix @ X - points).max() / scale
    assert err < EMBED_TOL
    assert np.allclose(emb.bary.sum(axis=1), 1.0, atol=1e-12)
    if inside:
        assert np.all(emb.distance == 0), "every point inside a kept cell"
        assert emb.bary.min() >= -1e-9
    return emb


def sphere_bound(h):
    """Volume of the unit ball grown by a cell diagonal: kept cells lie within it."""
    return 4.0 / 3.0 * math.pi * (1.0 + math.sqrt(3.0) * h) ** 3


# --------------------------------------------------------------------------------------
# voxel lattice
# --------------------------------------------------------------------------------------
