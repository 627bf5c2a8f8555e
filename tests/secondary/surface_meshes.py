"""Generated triangle meshes shared by the surface, mass and spring tests."""

import numpy as np


def grid(nx=3, ny=3, size=(1.0, 1.0)):
    """A flat ``nx * ny`` grid of squares in z = 0, each split into two triangles.

    Returns
    -------
    X : ((nx+1)(ny+1), 3) float
    F : (2 nx ny, 3) int
    """
    xs, ys = np.linspace(0, size[0], nx + 1), np.linspace(0, size[1], ny + 1)
    X = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    X = np.column_stack([X, np.zeros(len(X))])
    idx = np.arange(len(X)).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return X, F


def octahedron():
    X = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    return X, F
