"""Boundary faces (outward) and boundary vertices of tet meshes."""

import numpy as np
import pytest

from secondary.mesh import boundary_faces, boundary_vertices, signed_volumes
from tests.conftest import box_tets


def test_boundary_faces_single_tet():
    T = np.array([[0, 1, 2, 3]])
    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    F = boundary_faces(T)
    assert len(F) == 4
    c = X.mean(axis=0)
    for f in F:
        n = np.cross(X[f[1]] - X[f[0]], X[f[2]] - X[f[0]])
        assert n @ (X[f].mean(axis=0) - c) > 0
    assert signed_volumes(X, T)[0] == pytest.approx(1 / 6)


def test_boundary_of_a_box_is_closed_and_outward():
    X, T = box_tets(3, 2, 2, size=(3.0, 2.0, 1.0))
    F = boundary_faces(T)
    assert len(F) == 2 * 2 * (3 * 2 + 3 * 2 + 2 * 2)
    # closed: every boundary edge is in exactly two boundary faces
    e = np.sort(F[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert np.all(counts == 2)
    # outward: the divergence theorem gives the volume
    P = X[F]
    assert np.einsum("fi,fi->f", P[:, 0], np.cross(P[:, 1], P[:, 2])).sum() / 6.0 == pytest.approx(6.0)
    V = boundary_vertices(T)
    inner = np.all((X > 1e-9) & (X < np.array([3.0, 2.0, 1.0]) - 1e-9), axis=1)
    np.testing.assert_array_equal(V, np.flatnonzero(~inner))
    np.testing.assert_array_equal(V, np.unique(F))
