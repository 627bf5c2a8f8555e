"""Triangle areas, degenerate triangles and the edge adjacency."""

import numpy as np

from secondary.mesh import degenerate_triangles, triangle_areas, triangle_edges
from tests.secondary.surface_meshes import grid, octahedron


def test_areas(rng):
    X = np.array([[0, 0, 0], [2, 0, 0], [0, 3, 0], [1, 1, 0.0]])
    F = np.array([[0, 1, 2], [0, 2, 1], [0, 1, 1]])
    np.testing.assert_allclose(triangle_areas(X, F), [3.0, 3.0, 0.0])
    # rotating the mesh keeps the areas
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    np.testing.assert_allclose(triangle_areas(X @ Q.T, F), triangle_areas(X, F), atol=1e-12)


def test_degenerate_triangles_relative_to_the_mean_area():
    X, F = grid(3, 3)
    F = np.concatenate([F, [[0, 1, 2], [5, 5, 6]]])  # collinear, repeated vertex
    np.testing.assert_array_equal(degenerate_triangles(triangle_areas(X, F)), [18, 19])
    np.testing.assert_array_equal(degenerate_triangles(triangle_areas(1e-5 * X, F)), [18, 19])


def test_edges_of_a_grid_and_an_octahedron():
    X, F = grid(3, 3)
    top = triangle_edges(F)
    assert top.edges.shape == (3 * 4 * 2 + 9, 2)
    assert np.all(top.edges[:, 0] < top.edges[:, 1])
    np.testing.assert_array_equal(top.edges, np.unique(top.edges, axis=0))  # sorted, unique
    assert np.count_nonzero(top.valence == 1) == 12  # the border
    assert top.valence.sum() == 3 * len(F)
    # every half-edge maps to its edge, and lies opposite its triangle's third vertex
    f = len(F)
    for h in range(3 * f):
        t, k = h % f, h // f
        i, j = F[t, (k + 1) % 3], F[t, (k + 2) % 3]
        assert tuple(top.edges[top.edge_of[h]]) == (min(i, j), max(i, j))
        assert top.opposite[h] == F[t, k]
    # grouping: edge e's half-edges are by_edge[first[e]:first[e] + valence[e]]
    for e in range(len(top.edges)):
        group = top.by_edge[top.first[e]:top.first[e] + top.valence[e]]
        assert np.all(top.edge_of[group] == e) and np.all(np.diff(group) > 0)
    octa = triangle_edges(octahedron()[1])
    assert len(octa.edges) == 12 and np.all(octa.valence == 2)
