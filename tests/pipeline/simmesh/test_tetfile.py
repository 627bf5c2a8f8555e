"""Tet mesh files: MEDIT, gmsh and VTK, read back; every kind of bad file named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.simmesh import check_tets, orient_tets, signed_volumes, tet_mesh_from_file
from tests.conftest import require_asset
from tests.pipeline.simmesh.helpers import assert_embedded, face_counts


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
             # one point, one surface and one volume: the entities the blocks below use
             "$Entities", "1 0 1 1", "1 0 0 0 0", "1 0 0 0 1 1 1 0 0", "1 0 0 0 1 1 1 0 0",
             "$EndEntities",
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
    # the file's tets, the negative one (CUBE_T[2]) with two vertices swapped
    assert np.any(signed_volumes(CUBE_X, CUBE_T) < 0)
    assert np.array_equal(T, orient_tets(CUBE_X, CUBE_T))
    assert np.array_equal(np.sort(T, axis=1), np.sort(CUBE_T, axis=1))
    assert T.dtype == np.int64
    assert np.all(signed_volumes(X, T) > 0)
    assert np.isclose(signed_volumes(X, T).sum(), 1.0)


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
    p = tmp_path / "bin.msh"  # a binary header and nothing after it
    p.write_text("$MeshFormat\n4.1 1 8\n$EndMeshFormat\n")
    with pytest.raises(InputError, match="cannot read this file as gmsh") as err:
        tet_mesh_from_file(p)
    assert str(p) in str(err.value)
    p = write_msh22(tmp_path / "badtag.msh", CUBE_X, CUBE_T)
    p.write_text(p.read_text().replace(" 80\n", " 81\n"))
    with pytest.raises(InputError, match="node tags"):
        tet_mesh_from_file(p)
    p = tmp_path / "noelems.msh"
    p.write_text("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n1\n1 0 0 0\n$EndNodes\n"
                 "$Elements\n1\n1 15 2 0 1 1\n$EndElements\n")
    with pytest.raises(InputError, match="no tetrahedra"):
        tet_mesh_from_file(p)


def test_reference_sphere_mesh():
    SPHERE_MESH = require_asset("complementary-dynamics-cpp", "sphere", "sphere.mesh")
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


# --------------------------------------------------------------------------------------
# files written by meshio, in every format the reader takes
# --------------------------------------------------------------------------------------

#: (file name, meshio format, binary, whether the format holds more than one cell type)
MESHIO_FILES = [
    ("cube.mesh", "medit", False, True),
    ("cube.meshb", "medit", True, True),
    ("cube22.msh", "gmsh22", False, True),
    ("cube22b.msh", "gmsh22", True, True),
    ("cube41.msh", "gmsh", False, False),  # meshio writes gmsh 4 with one cell type only
    ("cube41b.msh", "gmsh", True, False),
    ("cube.vtu", "vtu", False, True),
    ("cube_b.vtu", "vtu", True, True),
    ("cube.vtk", "vtk", False, True),
    ("cube_b.vtk", "vtk", True, True),
]


def write_with_meshio(path, X, T, fmt, binary, mixed):
    meshio = pytest.importorskip("meshio")
    cells = [("triangle", T[:, :3]), ("tetra", T)] if mixed else [("tetra", T)]
    kwargs = {} if fmt == "medit" else {"binary": binary}
    meshio.write(path, meshio.Mesh(X, cells), file_format=fmt, **kwargs)
    return path


@pytest.mark.parametrize("name, fmt, binary, mixed", MESHIO_FILES)
def test_meshio_files_read_back(tmp_path, name, fmt, binary, mixed):
    X0 = CUBE_X * [1.5, 0.7, 2.0] + [0.1, -1.0 / 3.0, 7.0]  # coordinates that are not short
    p = write_with_meshio(tmp_path / name, X0, CUBE_T, fmt, binary, mixed)
    if binary and fmt.startswith("gmsh"):
        assert b"\x00" in p.read_bytes(), "a binary file"
    X, T = tet_mesh_from_file(p)
    assert X.dtype == np.float64 and X.dtype.isnative and T.dtype == np.int64
    if fmt in ("vtu", "vtk") and not binary:  # meshio writes ASCII VTK with 12 digits
        np.testing.assert_allclose(X, X0, rtol=1e-11, atol=0)
    else:  # bit for bit: the file holds the doubles
        np.testing.assert_array_equal(X, X0)
    np.testing.assert_array_equal(T, orient_tets(X0, CUBE_T))  # triangles skipped
    assert np.all(signed_volumes(X, T) > 0)
    assert np.isclose(signed_volumes(X, T).sum(), 1.5 * 0.7 * 2.0)


@pytest.mark.parametrize("name, fmt, binary, mixed",
                         [f for f in MESHIO_FILES if f[0] != "cube.mesh"])
def test_corrupt_files_name_the_file(tmp_path, name, fmt, binary, mixed):
    p = write_with_meshio(tmp_path / name, CUBE_X, CUBE_T, fmt, binary, mixed)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])  # cut in the middle
    with pytest.raises(InputError) as err:
        tet_mesh_from_file(p)
    assert err.value.path == str(p) and str(p) in str(err.value)
    p.write_bytes(b"\x00\x01 not a mesh \xff" * 7)
    with pytest.raises(InputError, match="cannot read|no tetrahedra|non-finite") as err:
        tet_mesh_from_file(p)
    assert err.value.path == str(p)


def test_corrupt_medit_names_the_file(tmp_path):
    p = write_medit(tmp_path / "cube.mesh", CUBE_X, CUBE_T)
    p.write_text(p.read_text().replace("Tetrahedra", "Tetrahedrons"))
    with pytest.raises(InputError, match="unknown MEDIT keyword 'Tetrahedrons'") as err:
        tet_mesh_from_file(p)
    assert err.value.path == str(p)
    p.write_bytes(b"\xff\xfe\x00 binary junk")
    with pytest.raises(InputError, match="not a text file") as err:
        tet_mesh_from_file(p)
    assert err.value.path == str(p)


@pytest.mark.parametrize("suffix", [".mesh", ".msh", ".vtu"])
def test_degenerate_tets_are_refused_naming_the_file(tmp_path, suffix):
    X = np.vstack([CUBE_X, [[0.5, 0.5, 0.0]]])  # a ninth vertex, on the bottom face
    T = np.vstack([CUBE_T, [[0, 1, 2, 8]]])  # four coplanar vertices
    p = tmp_path / f"flat{suffix}"
    if suffix == ".mesh":
        write_medit(p, X, T)
    else:
        write_with_meshio(p, X, T, {".msh": "gmsh22", ".vtu": "vtu"}[suffix], False, False)
    with pytest.raises(InputError, match=r"1 of 6 tetrahedra have zero volume.*\[5\]") as err:
        tet_mesh_from_file(p)
    assert err.value.path == str(p)


def test_only_linear_tets_are_read(tmp_path):
    meshio = pytest.importorskip("meshio")
    p = tmp_path / "tris.vtu"
    meshio.write(p, meshio.Mesh(CUBE_X, [("triangle", CUBE_T[:, :3])]))
    with pytest.raises(InputError, match="no tetrahedra.*it has triangle"):
        tet_mesh_from_file(p)


def test_a_folder_or_pipe_named_as_the_tet_mesh_is_said_to_be_one(tmp_path):
    """Second probe of issue 16: a folder or a named pipe at a sim_mesh path was "tet
    mesh file not found"."""
    import os

    (tmp_path / "d.mesh").mkdir()
    os.mkfifo(tmp_path / "p.mesh")
    for name, kind in (("d.mesh", "a folder"), ("p.mesh", "a named pipe")):
        with pytest.raises(InputError, match=kind) as err:
            tet_mesh_from_file(tmp_path / name)
        assert name in str(err.value)
