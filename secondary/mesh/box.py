"""A box of cubes split into tets: the generated mesh of the small test and benchmark scenes."""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["box_tets"]


def box_tets(nx: int, ny: int, nz: int, size=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0)):
    """A box of ``nx * ny * nz`` cubes, each split into six positively oriented tets
    (the six paths from a cube's first corner to its opposite one).

    Returns
    -------
    X : ((nx+1)(ny+1)(nz+1), 3) float
    T : (6 nx ny nz, 4) int
    """
    axes = [np.linspace(o, o + s, k + 1) for o, s, k in zip(origin, size, (nx, ny, nz))]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    idx = np.arange(len(X)).reshape(nx + 1, ny + 1, nz + 1)
    tets = []
    for i, j, k in itertools.product(range(nx), range(ny), range(nz)):
        for perm in itertools.permutations(range(3)):
            corner = [0, 0, 0]
            path = [idx[i, j, k]]
            for ax in perm:
                corner[ax] = 1
                path.append(idx[i + corner[0], j + corner[1], k + corner[2]])
            tets.append(path)
    T = np.array(tets)
    P = X[T]
    vol = np.linalg.det(P[:, 1:] - P[:, :1])
    T[vol < 0] = T[vol < 0][:, [1, 0, 2, 3]]
    return X, T
