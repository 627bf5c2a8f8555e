"""The voxel-lattice tet mesh: conforming, positively oriented, filled, every surface
vertex inside; open, non-manifold and self-intersecting surfaces."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from pipeline.errors import InputError
from pipeline.simmesh import signed_volumes, voxel_tet_mesh
from tests.conftest import require_asset
from tests.pipeline.simmesh.helpers import assert_embedded, assert_good_lattice, sphere_bound


def test_single_cube_is_six_tets():
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    X, T, cells, lat = voxel_tet_mesh(box.vertices, box.faces, 1, return_cells=True)
    assert X.shape == (8, 3) and T.shape == (6, 4) and len(cells) == 1
    assert np.isclose(signed_volumes(X, T).sum(), 8.0)
    assert_good_lattice(X, T, cells)


def test_aligned_box_is_exact():
    box = trimesh.creation.box(extents=(1.0, 0.6, 0.4))
    X, T, cells, lat = voxel_tet_mesh(box.vertices, box.faces, 10, return_cells=True)
    assert tuple(lat["shape"]) == (10, 6, 4)
    assert len(cells) == 240
    assert np.isclose(signed_volumes(X, T).sum(), 0.24)
    assert_good_lattice(X, T, cells)
    assert_embedded(X, T, box.vertices)


@pytest.mark.parametrize("resolution", [8, 16, 32])
def test_icosphere_volume_and_conformity(resolution):
    s = trimesh.creation.icosphere(subdivisions=3)
    X, T, cells, lat = voxel_tet_mesh(s.vertices, s.faces, resolution, return_cells=True)
    assert_good_lattice(X, T, cells)
    vol = signed_volumes(X, T).sum()
    assert s.volume <= vol <= sphere_bound(lat["h"])
    assert np.any(~lat["surface"]), "the inside is filled"
    assert_embedded(X, T, s.vertices)


def test_volume_converges():
    s = trimesh.creation.icosphere(subdivisions=4)
    err = []
    for res in (10, 20, 40):
        X, T = voxel_tet_mesh(s.vertices, s.faces, res)
        err.append(signed_volumes(X, T).sum() - s.volume)
    assert err[0] > err[1] > err[2] > 0
    assert err[2] < 0.7 * err[1] < 0.7**2 * err[0]


def test_rotated_box():
    box = trimesh.creation.box(extents=(1.0, 0.5, 0.3))
    R = trimesh.transformations.rotation_matrix(0.7, [1.0, 2.0, 3.0])
    box.apply_transform(R)
    X, T, cells, lat = voxel_tet_mesh(box.vertices, box.faces, 20, return_cells=True)
    assert_good_lattice(X, T, cells)
    vol = signed_volumes(X, T).sum()
    s = math.sqrt(3.0) * lat["h"]
    assert box.volume <= vol <= (1.0 + 2 * s) * (0.5 + 2 * s) * (0.3 + 2 * s)
    assert_embedded(X, T, box.vertices)


def test_open_box():
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    R = trimesh.transformations.rotation_matrix(0.3, [0.0, 1.0, 0.2])
    box.apply_transform(R)
    top = np.argsort(-box.triangles_center[:, 2])[:2]  # the two triangles of one face
    keep = np.setdiff1d(np.arange(len(box.faces)), top)
    open_faces = box.faces[keep]
    assert not trimesh.Trimesh(box.vertices, open_faces).is_watertight
    Xc, Tc = voxel_tet_mesh(box.vertices, box.faces, 12)
    X, T, cells, lat = voxel_tet_mesh(box.vertices, open_faces, 12, return_cells=True)
    assert_good_lattice(X, T, cells)
    assert signed_volumes(X, T).sum() < signed_volumes(Xc, Tc).sum()
    assert np.all(lat["surface"]), "the flood got in through the hole: only the shell"
    # the render vertices and points sampled on the remaining faces are all inside
    pts, _ = trimesh.sample.sample_surface(trimesh.Trimesh(box.vertices, open_faces), 500,
                                           seed=1)
    assert_embedded(X, T, np.vstack([box.vertices, pts]))


def test_overlapping_boxes_self_intersecting():
    a = trimesh.creation.box(extents=(1.0, 0.4, 0.4))
    b = trimesh.creation.box(extents=(0.4, 1.0, 0.4))
    b.apply_translation([0.2, 0.2, 0.1])
    V = np.vstack([a.vertices, b.vertices])
    F = np.vstack([a.faces, b.faces + len(a.vertices)])
    X, T, cells, lat = voxel_tet_mesh(V, F, 24, return_cells=True)
    assert_good_lattice(X, T, cells)
    # the union: both boxes minus their overlap
    overlap = 0.4 * 0.4 * 0.3
    union = 2 * 0.16 - overlap
    vol = signed_volumes(X, T).sum()
    s = math.sqrt(3.0) * lat["h"]
    assert union <= vol <= union + 2 * s * (2 * (a.area + b.area))
    assert np.any(~lat["surface"])
    # the centre of the overlap is inside a kept cell that is not a surface cell
    emb = assert_embedded(X, T, np.vstack([V, [[0.1, 0.1, 0.1]]]))
    assert emb.distance[-1] == 0


def test_non_manifold_and_degenerate_faces():
    s = trimesh.creation.icosphere(subdivisions=2)
    V = np.vstack([s.vertices, [[0.0, 0.0, 1.6], [0.3, 0.0, 1.6]]])
    n = len(s.vertices)
    top = int(np.argmax(s.vertices[:, 2]))
    F = np.vstack([
        s.faces,
        s.faces[:5],  # duplicated faces
        [[top, n, n + 1]],  # a fin sticking out of the sphere
        [[0, 0, 1]],  # a degenerate face
    ])
    X, T, cells, lat = voxel_tet_mesh(V, F, 16, return_cells=True)
    assert_good_lattice(X, T, cells)
    assert_embedded(X, T, V)


def test_flat_surface():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    X, T, cells, lat = voxel_tet_mesh(V, F, 5, return_cells=True)
    assert tuple(lat["shape"]) == (5, 5, 1)
    assert len(cells) == 25
    assert_good_lattice(X, T, cells)
    assert_embedded(X, T, V)


def test_voxel_bad_input():
    box = trimesh.creation.box()
    with pytest.raises(InputError, match="resolution"):
        voxel_tet_mesh(box.vertices, box.faces, 0)
    bad = np.array(box.vertices)
    bad[3, 1] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        voxel_tet_mesh(bad, box.faces, 4)
    with pytest.raises(InputError, match="outside"):
        voxel_tet_mesh(box.vertices, box.faces + 100, 4)
    with pytest.raises(InputError, match="zero extent"):
        voxel_tet_mesh(np.zeros((3, 3)), [[0, 1, 2]], 4)


def test_a_fine_lattice_is_built_whole_and_valid():
    # its speed is measured by bench/voxel_bench.py, not here
    s = trimesh.creation.icosphere(subdivisions=4)
    X, T = voxel_tet_mesh(s.vertices, s.faces, 60)
    assert len(T) // 6 > 100_000
    P = X[T]
    assert np.all(np.linalg.det(P[:, 1:] - P[:, :1]) > 0)
    assert len(np.unique(T)) == len(X)   # no vertex left unused


def test_spot_every_vertex_embedded():
    from pipeline.reference.scene import read_obj

    # the project's own OBJ reader: trimesh would load spot's texture (and need Pillow)
    V, F = read_obj(require_asset("meshes", "spot", "spot_triangulated.obj"))
    spot = trimesh.Trimesh(V, F, process=False)
    for res in (20, 40):
        X, T, cells, lat = voxel_tet_mesh(spot.vertices, spot.faces, res, return_cells=True)
        assert_good_lattice(X, T, cells)
        assert signed_volumes(X, T).sum() >= spot.volume
        assert_embedded(X, T, np.asarray(spot.vertices))


# --------------------------------------------------------------------------------------
# orientation and degeneracy
# --------------------------------------------------------------------------------------
