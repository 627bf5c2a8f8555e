"""The triangle surface mesh: topology, areas, its Laplacian and its input checks."""

import numpy as np
import pytest

from secondary.surface import SurfaceMesh
from tests.secondary.surface_meshes import grid, octahedron


def test_grid_topology_and_areas():
    X, F = grid(3, 3)
    mesh = SurfaceMesh(X, F)
    assert mesh.n_vertices == 16 and mesh.n_dofs == 48 and mesh.n_faces == 18
    assert mesh.edges.shape == (3 * 4 * 2 + 9, 2)  # grid lines and one diagonal a square
    assert np.all(mesh.edges[:, 0] < mesh.edges[:, 1])
    assert len(np.unique(mesh.edges, axis=0)) == len(mesh.edges)
    # every edge but the 12 on the border is shared by two triangles
    assert len(mesh.interior_edges) == len(mesh.edges) - 12
    assert mesh.bending_pairs.shape == (len(mesh.edges) - 12, 2)
    # each bending pair is opposite its edge: the four form the two triangles
    tris = {tuple(sorted(f)) for f in F.tolist()}
    for (i, j), (p, q) in zip(mesh.edges[mesh.interior_edges], mesh.bending_pairs):
        assert tuple(sorted((i, j, p))) in tris and tuple(sorted((i, j, q))) in tris
    assert mesh.areas.sum() == pytest.approx(1.0)
    assert mesh.vertex_areas.sum() == pytest.approx(1.0)
    assert mesh.edge_areas.sum() == pytest.approx(1.0)
    assert mesh.diameter == pytest.approx(np.sqrt(2.0))
    np.testing.assert_array_equal(mesh.surface_vertices, np.arange(16))


def test_closed_meshes_have_a_bending_spring_per_edge():
    trimesh = pytest.importorskip("trimesh")
    ico = trimesh.creation.icosphere(subdivisions=1)
    mesh = SurfaceMesh(ico.vertices, ico.faces)
    assert len(mesh.edges) == 3 * mesh.n_faces // 2
    assert mesh.n_vertices - len(mesh.edges) + mesh.n_faces == 2
    assert len(mesh.bending_pairs) == len(mesh.edges)
    # an octahedron's opposite vertices are each the pair of four different edges
    octa = SurfaceMesh(*octahedron())
    pairs, counts = np.unique(octa.bending_pairs, axis=0, return_counts=True)
    np.testing.assert_array_equal(pairs, [[0, 1], [2, 3], [4, 5]])
    np.testing.assert_array_equal(counts, [4, 4, 4])


def test_laplacian_is_psd_and_exact_on_linear_functions(rng):
    X, F = grid(3, 3)
    X = X.copy()
    idx = np.arange(16).reshape(4, 4)
    interior = idx[1:-1, 1:-1].ravel()
    X[interior, :2] += 0.05 * rng.normal(size=(len(interior), 2))  # irregular, still flat
    mesh = SurfaceMesh(X, F)
    L = mesh.laplacian.toarray()
    np.testing.assert_allclose(L, L.T, atol=1e-12)
    assert np.linalg.eigvalsh(L).min() >= -1e-10
    np.testing.assert_allclose(L @ np.ones(16), 0.0, atol=1e-10)
    f = X @ [0.7, -1.3, 0.0] + 0.2
    np.testing.assert_allclose((L @ f)[interior], 0.0, atol=1e-10)
    assert np.abs(L @ f).max() > 1e-3  # the border rows are not zero: the check can fail


@pytest.mark.parametrize("bad, message", [
    ("nan", "NaN"), ("index", r"must lie in \[0, 15\]"), ("zero_area", "2 of 20 rest triangles"),
])


def test_surface_mesh_validation(bad, message):
    X, F = grid(3, 3)
    X, F = X.copy(), F.copy()
    if bad == "nan":
        X[3, 1] = np.nan
    elif bad == "index":
        F[4, 2] = 16
    else:
        F = np.concatenate([F, [[0, 1, 2], [5, 5, 6]]])  # collinear, repeated vertex
    with pytest.raises(ValueError, match=message):
        SurfaceMesh(X, F)
    if bad == "zero_area":
        with pytest.raises(ValueError, match=r"first: \[18, 19\]"):
            SurfaceMesh(X, F)


def test_mesh_does_not_freeze_the_callers_arrays():
    X, F = grid(2, 2)
    mesh = SurfaceMesh(X, F)
    X[0, 0] = 5.0  # still writable, and the mesh kept its own copy
    assert mesh.X[0, 0] == 0.0
    with pytest.raises(ValueError):
        mesh.X[0, 0] = 1.0


# --- masses ---------------------------------------------------------------------------
