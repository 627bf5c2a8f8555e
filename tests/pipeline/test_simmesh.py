"""Tests of pipeline.simmesh: voxel tet meshes, tet mesh files, embedding, weight transfer."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from pipeline.errors import InputError
from pipeline.simmesh import (
    Embedding,
    check_tets,
    embed,
    orient_tets,
    signed_volumes,
    tet_mesh_from_file,
    transfer_weights,
    voxel_tet_mesh,
)

ASSETS = Path(__file__).resolve().parents[3] / "shared" / "assets"
SPHERE_MESH = ASSETS / "complementary-dynamics-cpp" / "sphere" / "sphere.mesh"
SPOT_OBJ = ASSETS / "meshes" / "spot" / "spot_triangulated.obj"

#: Reproduction of embedded points, relative to the mesh size.
EMBED_TOL = 1e-12


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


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


def test_voxel_speed():
    s = trimesh.creation.icosphere(subdivisions=4)
    voxel_tet_mesh(s.vertices, s.faces, 8)  # warm up
    t0 = time.perf_counter()
    X, T = voxel_tet_mesh(s.vertices, s.faces, 60)
    dt = time.perf_counter() - t0
    assert len(T) // 6 > 100_000
    assert dt < 2.0, f"{len(T) // 6} cells took {dt:.2f} s"


@pytest.mark.skipif(not SPOT_OBJ.exists(), reason=f"shared assets absent: {SPOT_OBJ}")
def test_spot_every_vertex_embedded():
    from pipeline.refscene import read_obj

    # the project's own OBJ reader: trimesh would load spot's texture (and need Pillow)
    V, F = read_obj(SPOT_OBJ)
    spot = trimesh.Trimesh(V, F, process=False)
    for res in (20, 40):
        X, T, cells, lat = voxel_tet_mesh(spot.vertices, spot.faces, res, return_cells=True)
        assert_good_lattice(X, T, cells)
        assert signed_volumes(X, T).sum() >= spot.volume
        assert_embedded(X, T, np.asarray(spot.vertices))


# --------------------------------------------------------------------------------------
# orientation and degeneracy
# --------------------------------------------------------------------------------------


def test_orient_and_check_tets():
    box = trimesh.creation.box()
    X, T = voxel_tet_mesh(box.vertices, box.faces, 3)
    flipped = T.copy()
    flipped[::2] = flipped[::2, [1, 0, 2, 3]]
    assert np.count_nonzero(signed_volumes(X, flipped) < 0) == (len(T) + 1) // 2
    fixed = orient_tets(X, flipped)
    assert np.all(signed_volumes(X, fixed) > 0)
    assert np.array_equal(np.sort(fixed, axis=1), np.sort(T, axis=1))
    vol = check_tets(X, fixed)
    assert np.allclose(vol, signed_volumes(X, fixed))
    # a zero-volume tet: four coplanar points
    X2 = np.vstack([X, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]])
    n = len(X)
    T2 = np.vstack([T, [[n, n + 1, n + 2, n + 3]], [[0, 0, 1, 2]]])
    with pytest.raises(InputError, match=r"2 of \d+ tetrahedra have zero volume") as err:
        check_tets(X2, T2, path="char.mesh")
    assert str(len(T)) in str(err.value) and "char.mesh" in str(err.value)


# --------------------------------------------------------------------------------------
# embedding
# --------------------------------------------------------------------------------------


def brute_nearest_distance(X, T, p):
    from pipeline.simmesh import _point_tet_distance

    C = X[T]
    d = _point_tet_distance(np.repeat(p[None], len(T), axis=0), C)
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


@pytest.mark.parametrize("use_tets", [False, True])
def test_transfer_weights(use_tets):
    s = trimesh.creation.icosphere(subdivisions=3)
    P = np.asarray(s.vertices)
    X, T = voxel_tet_mesh(P, s.faces, 12)
    # three smooth weights of height
    z = (P[:, 2] + 1) / 2
    Wr = np.column_stack([(1 - z) ** 2, 2 * z * (1 - z), z**2])
    W = transfer_weights(P, Wr, X, T=T if use_tets else None)
    assert W.shape == (len(X), 3)
    assert W.min() >= 0
    assert np.allclose(W.sum(axis=1), 1.0, atol=1e-12)
    # weights stay close to the same function of height on the sim vertices
    zx = np.clip((X[:, 2] + 1) / 2, 0, 1)
    Wx = np.column_stack([(1 - zx) ** 2, 2 * zx * (1 - zx), zx**2])
    err = np.abs(W - Wx).max(axis=1)
    near = np.linalg.norm(X, axis=1) > 0.8
    assert err[near].max() < 0.25
    if use_tets:  # the harmonic extension also fills the inside smoothly
        assert err.max() < 0.25
    # a weight that is 1 everywhere stays 1
    W1 = transfer_weights(P, np.ones((len(P), 1)), X, T=T if use_tets else None)
    assert np.allclose(W1, 1.0)


def test_transfer_weights_clips_and_checks():
    P = np.random.default_rng(0).normal(size=(30, 3))
    X = np.random.default_rng(1).normal(size=(10, 3))
    Wr = np.column_stack([np.full(30, 1.2), np.full(30, -0.2)])
    W = transfer_weights(P, Wr, X)
    assert W.min() >= 0 and np.allclose(W.sum(axis=1), 1.0)
    with pytest.raises(InputError, match="shape"):
        transfer_weights(P, Wr[:5], X)
    with pytest.raises(InputError, match="zero total weight"):
        transfer_weights(P, np.zeros((30, 2)), X)


# --------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------

# a unit cube as five tets around the corner tet (0, 3, 5, 6) (1-based in the files)
CUBE_X = np.array(
    [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]],
    dtype=float,
)
CUBE_T = np.array(
    [[0, 1, 3, 5], [0, 3, 2, 6], [0, 5, 4, 6], [3, 6, 5, 7], [0, 3, 6, 5]], dtype=np.int64
)


def write_medit(path, X, T, extra=True, tet_offset=1):
    lines = ["MeshVersionFormatted 2", "# a comment", "Dimension", "3", "Vertices", str(len(X))]
    lines += [f"{x:.17g} {y:.17g} {z:.17g} 0" for x, y, z in X]
    if extra:
        lines += ["Edges", "1", "1 2 0", "Triangles", "2", "1 2 3 1", "2 3 4 1"]
    lines += ["Tetrahedra", str(len(T))]
    lines += [" ".join(str(i + tet_offset) for i in t) + " 7" for t in T]
    if extra:
        lines += ["Corners", "1", "1", "End"]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_msh22(path, X, T, tags=None):
    tags = np.arange(1, len(X) + 1) * 10 if tags is None else tags
    lines = ["$MeshFormat", "2.2 0 8", "$EndMeshFormat", "$Nodes", str(len(X))]
    lines += [f"{t} {x:.17g} {y:.17g} {z:.17g}" for t, (x, y, z) in zip(tags, X)]
    lines += ["$EndNodes", "$Elements", str(len(T) + 2)]
    lines += [f"1 15 2 0 1 {tags[0]}", f"2 2 2 0 1 {tags[0]} {tags[1]} {tags[2]}"]
    lines += [f"{3 + i} 4 2 1 1 " + " ".join(str(tags[j]) for j in t) for i, t in enumerate(T)]
    lines += ["$EndElements"]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_msh41(path, X, T):
    tags = np.arange(1, len(X) + 1) + 100
    n = len(X)
    half = n // 2
    lines = ["$MeshFormat", "4.1 0 8", "$EndMeshFormat",
             "$Entities", "0 0 0 1", "1 0 0 0 1 1 1 0 0", "$EndEntities",
             "$Nodes", f"2 {n} {tags.min()} {tags.max()}"]
    for block, dim in ((slice(0, half), 0), (slice(half, n), 3)):
        bt = tags[block]
        lines.append(f"{dim} 1 0 {len(bt)}")
        lines += [str(t) for t in bt]
        lines += [f"{x:.17g} {y:.17g} {z:.17g}" for x, y, z in X[block]]
    lines += ["$EndNodes", "$Elements", f"2 {len(T) + 1} 1 {len(T) + 1}",
              "2 1 2 1", f"1 {tags[0]} {tags[1]} {tags[2]}",
              f"3 1 4 {len(T)}"]
    lines += [f"{2 + i} " + " ".join(str(tags[j]) for j in t) for i, t in enumerate(T)]
    lines += ["$EndElements"]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("writer, name", [(write_medit, "cube.mesh"),
                                          (write_msh22, "cube.msh"),
                                          (write_msh41, "cube41.msh")])
def test_readers(tmp_path, writer, name):
    X, T = tet_mesh_from_file(writer(tmp_path / name, CUBE_X, CUBE_T))
    assert np.array_equal(X, CUBE_X)
    assert np.array_equal(T, CUBE_T)
    assert T.dtype == np.int64
    assert np.isclose(np.abs(signed_volumes(X, T)).sum(), 1.0)


def test_medit_minimal(tmp_path):
    X, T = tet_mesh_from_file(write_medit(tmp_path / "m.mesh", CUBE_X, CUBE_T, extra=False))
    assert X.shape == (8, 3) and T.shape == (5, 4)


def test_reader_errors(tmp_path):
    with pytest.raises(InputError, match="not found") as err:
        tet_mesh_from_file(tmp_path / "missing.mesh")
    assert "missing.mesh" in str(err.value)
    with pytest.raises(InputError, match="extension"):
        tet_mesh_from_file(tmp_path / "x.obj")
    p = write_medit(tmp_path / "notets.mesh", CUBE_X, CUBE_T[:0])
    with pytest.raises(InputError, match="no tetrahedra") as err:
        tet_mesh_from_file(p)
    assert str(p) in str(err.value)
    p = write_medit(tmp_path / "range.mesh", CUBE_X, CUBE_T, tet_offset=4)
    with pytest.raises(InputError, match="outside") as err:
        tet_mesh_from_file(p)
    assert str(p) in str(err.value)
    p = write_medit(tmp_path / "zero.mesh", CUBE_X, CUBE_T, tet_offset=0)  # 0-based by mistake
    with pytest.raises(InputError, match="outside"):
        tet_mesh_from_file(p)
    Xn = CUBE_X.copy()
    Xn[2, 0] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        tet_mesh_from_file(write_medit(tmp_path / "nan.mesh", Xn, CUBE_T))
    with pytest.raises(InputError, match="non-finite"):
        tet_mesh_from_file(write_msh22(tmp_path / "nan.msh", Xn, CUBE_T))
    p = tmp_path / "trunc.mesh"
    p.write_text("MeshVersionFormatted 1\nDimension 3\nVertices\n3\n0 0 0 0\n1 1 1 0\n")
    with pytest.raises(InputError, match="expected 3 lines"):
        tet_mesh_from_file(p)
    p = tmp_path / "bin.msh"
    p.write_text("$MeshFormat\n4.1 1 8\n$EndMeshFormat\n")
    with pytest.raises(InputError, match="binary"):
        tet_mesh_from_file(p)
    p = write_msh22(tmp_path / "badtag.msh", CUBE_X, CUBE_T)
    p.write_text(p.read_text().replace(" 80\n", " 81\n"))
    with pytest.raises(InputError, match="node tags"):
        tet_mesh_from_file(p)
    p = tmp_path / "noelems.msh"
    p.write_text("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n1\n1 0 0 0\n$EndNodes\n"
                 "$Elements\n1\n1 15 2 0 1 1\n$EndElements\n")
    with pytest.raises(InputError, match="no tetrahedra"):
        tet_mesh_from_file(p)


@pytest.mark.skipif(not SPHERE_MESH.exists(), reason=f"shared assets absent: {SPHERE_MESH}")
def test_reference_sphere_mesh():
    X, T = tet_mesh_from_file(SPHERE_MESH)
    assert X.shape == (67, 3) and T.shape == (181, 4)
    assert T.min() == 0 and T.max() == 66
    T = orient_tets(X, T)
    vol = check_tets(X, T, path=SPHERE_MESH)
    assert np.all(vol > 0)
    # a coarse tet mesh of the unit sphere: a bit less than the ball's volume
    assert 0.8 * 4 / 3 * math.pi < vol.sum() < 4 / 3 * math.pi
    keys, counts = face_counts(T)
    assert counts.max() == 2
    # its own vertices embed exactly
    assert_embedded(X, T, X)


def test_tetrahedralize_optional():
    pytest.importorskip("wildmeshing", reason="optional package wildmeshing not installed")
    from pipeline.simmesh import tetrahedralize

    s = trimesh.creation.icosphere(subdivisions=2)
    X, T = tetrahedralize(s.vertices, s.faces, edge_length_r=0.1)
    vol = check_tets(X, T)
    assert np.all(vol > 0)
    assert abs(vol.sum() - s.volume) < 0.05 * s.volume


def test_displacement_transfer_is_exact_for_affine_motions():
    import trimesh

    from pipeline.simmesh import DisplacementTransfer, embed, voxel_tet_mesh

    s = trimesh.creation.icosphere(subdivisions=2)
    V, F = np.asarray(s.vertices), np.asarray(s.faces)
    X, T = voxel_tet_mesh(V, F, 8)
    E = embed(X, T, V).matrix
    transfer = DisplacementTransfer(X, T, E, V)
    rng = np.random.default_rng(3)
    A = np.eye(3) + 0.3 * rng.normal(size=(3, 3))
    b = rng.normal(size=3)
    u_sim = transfer(V @ A.T + b - V)
    np.testing.assert_allclose(u_sim, X @ A.T + b - X, atol=1e-7)
    # a non-affine field is carried smoothly and boundedly
    u = np.sin(3 * V)
    w = transfer(u)
    assert np.all(np.isfinite(w)) and np.abs(w).max() <= 1.5 * np.abs(u).max()
