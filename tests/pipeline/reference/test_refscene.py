"""The reference-scene reader: the three shipped scenes, and every kind of bad input.

Bad-input tests run on a tiny scene generated into tmp_path (no assets needed); the
shipped scenes are read from ../shared/assets (or $SECONDARY_ASSETS) and skipped without.
"""

import itertools
import json

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.reference.scene import read_reference_scene
from rigs import euler_to_matrix, lbs_deform
from tests.conftest import require_asset


def scene_json(name):
    """A shipped reference scene's .json (skips the test where the assets are absent)."""
    return require_asset("complementary-dynamics-cpp", name, f"{name}.json")


# --------------------------------------------------------------------------- helpers


def _grid(nx):
    """nx unit cubes along x, 6 positive Kuhn tets each."""
    xs = np.arange(nx + 1.0)
    X = np.array([(x, y, z) for x in xs for y in (0.0, 1.0) for z in (0.0, 1.0)])

    def vid(i, j, k):
        return 4 * i + 2 * j + k

    T = []
    for i in range(nx):
        for perm in itertools.permutations(range(3)):
            v = [i, 0, 0]
            tet = [vid(*v)]
            for a in perm:
                v = list(v)
                v[a] += 1
                tet.append(vid(*v))
            T.append(tet)
    T = np.array(T)
    P = X[T]
    det = np.linalg.det(np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]], -1))
    T[det < 0] = T[det < 0][:, [1, 0, 2, 3]]
    return X, T


def _floats(a):
    return tuple(repr(float(v)) for v in np.ravel(a))


def _fmt(rows):
    return "\n".join(" ".join(repr(float(v)) if not isinstance(v, (int, np.integer)) else str(v) for v in r) for r in rows)


def write_scene(d, *, bones=False, frames=3, offset=(10.0, 20.0, 30.0), mult=4.0):
    """A tiny scene: 2 cubes along x (12 tets, 12 vertices), in units offset and scaled.

    Point handles at both ends (weights one-hot by x), or a 2-bone chain along x. The
    animation's frame 0 is the rest pose, frame 1 a translation, frame 2 a rotation.
    """
    d.mkdir(parents=True, exist_ok=True)
    X, T = _grid(2)
    X = X * mult + np.array(offset)
    n = len(X)
    (d / "tiny.mesh").write_text(
        "MeshVersionFormatted 1\nDimension\n3\nVertices\n%d\n%s\nTetrahedra\n%d\n%s\nEnd\n"
        % (n, _fmt([list(x) + [1] for x in X]), len(T), _fmt([list(t + 1) + [1] for t in T]))
    )
    left = (X[:, 0] < X[:, 0].mean()).astype(float)
    W = np.stack([left, 1 - left], axis=1)
    y, z = offset[1] + 0.5 * mult, offset[2] + 0.5 * mult
    if bones:
        C = np.array([[offset[0], y, z], [offset[0] + mult, y, z], [offset[0] + 2 * mult, y, z]])
        tgf = "1 %s %s %s\n2 %s %s %s\n3 %s %s %s\n#\n1 2 1 0 0 0\n2 3 1 0 0 0\n#\n" % _floats(C)
        # header; root rest tran, root rest euler; bone rest eulers; frames
        rows = [[2, frames], list(C[0]), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
        for k in range(frames):
            tran = C[0] + ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])[k % 3]
            b0 = ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 90.0])[k % 3]
            rows += [[0.0, 0.0, 0.0], list(tran), b0, [0.0, 0.0, 0.0]]
    else:
        C = np.array([[offset[0], y, z], [offset[0] + 2 * mult, y, z]])
        tgf = "1 %s %s %s\n2 %s %s %s\n#\n#\n" % _floats(C)
        rows = [[2, frames], list(C[0]), [0.0, 0.0, 0.0], list(C[1]), [0.0, 0.0, 0.0]]
        for k in range(frames):
            d0 = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])[k % 3]
            e1 = ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 90.0])[k % 3]
            rows += [list(C[0] + d0), [0.0, 0.0, 0.0], list(C[1]), e1]
    (d / "tiny.tgf").write_text(tgf)
    (d / "tiny_anim.txt").write_text(_fmt(rows) + "\n")
    (d / "tiny.dmat").write_text("%d %d\n%s\n" % (W.shape[1], n, "\n".join(_floats(W.T))))
    (d / "tiny.obj").write_text(
        "\n".join("v %s %s %s" % _floats(x) for x in X[:4]) + "\nvn 0 0 1\nf 1//1 2//1 4//1 3//1\n"
    )
    cfg = {"mesh_file": "tiny.mesh", "handle_file": "tiny.tgf", "weight_file": "tiny.dmat",
           "anim_file": "tiny_anim.txt", "dt": 0.01, "YM": 1e5, "pr": 0.4, "scale": 1, "model": "arap"}
    (d / "tiny.json").write_text(json.dumps(cfg))
    return d / "tiny.json"


def _edit(path, fn):
    path.write_text(fn(path.read_text()))


def _raises(json_path, match, file=None, key=None):
    with pytest.raises(InputError, match=match) as e:
        read_reference_scene(json_path)
    if file is not None:
        assert e.value.path is not None and e.value.path.endswith(file), e.value.path
        assert file in str(e.value)
    if key is not None:
        assert e.value.key == key
    return e.value


# --------------------------------------------------------------------------- tiny scenes


def test_tiny_point_scene_conventions(tmp_path):
    s = read_reference_scene(write_scene(tmp_path))
    assert (s.X.shape, s.T.shape, s.weights.shape, s.transforms.shape) == ((12, 3), (12, 4), (12, 2), (3, 2, 3, 4))
    assert s.kind == "points" and s.bone_edges.shape == (0, 2)
    # normalisation: bbox centre to the origin, largest coordinate 1 (x half-extent 4)
    np.testing.assert_allclose(s.center, [14.0, 22.0, 32.0])
    assert s.scale == pytest.approx(4.0)
    assert s.X.max() == pytest.approx(1.0)
    np.testing.assert_allclose(s.to_original_units(s.X), _grid(2)[0] * 4 + [10, 20, 30])
    np.testing.assert_allclose(s.render_vertices, s.X[:4])
    np.testing.assert_array_equal(s.render_faces, [[0, 1, 3], [0, 3, 2]])  # quad as a fan
    assert s.dt == 0.01 and s.youngs_modulus == 1e5 and s.poisson_ratio == 0.4 and s.model == "arap"
    # frame 0 is the rest pose; frame 1 translates handle 0 by 1 unit = 1/4 normalised
    assert np.abs(s.rig_displacement(0)).max() < 1e-14
    A1 = s.transforms[1]
    np.testing.assert_allclose(A1[0, :, :3], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(A1[0, :, 3], [0.25, 0, 0], atol=1e-15)
    # frame 2 rotates handle 1 by 90 degrees about z, about its own position
    A2 = s.transforms[2, 1]
    np.testing.assert_allclose(A2[:, :3], euler_to_matrix([0, 0, np.pi / 2]), atol=1e-15)
    c = s.handles[1]
    np.testing.assert_allclose(A2[:, :3] @ c + A2[:, 3], c, atol=1e-15)
    # the rig displacement is the LBS of these transforms
    u = s.rig_displacement(2).reshape(-1, 3)
    np.testing.assert_allclose(u, lbs_deform(s.X, s.weights, s.transforms[2]) - s.X, atol=1e-14)
    with pytest.raises(IndexError):
        s.rig_displacement(3)


def test_tiny_bone_scene_conventions(tmp_path):
    s = read_reference_scene(write_scene(tmp_path, bones=True))
    assert s.kind == "bones" and s.n_handles == 2 and len(s.handles) == 3
    np.testing.assert_array_equal(s.bone_parents, [-1, 0])
    assert np.abs(s.rig_displacement(0)).max() < 1e-14
    # frame 1: the (single) root moves by root_tran - root_rest_tran, the child follows
    for b in range(2):
        np.testing.assert_allclose(s.transforms[1, b, :, :3], np.eye(3), atol=1e-15)
        np.testing.assert_allclose(s.transforms[1, b, :, 3], [0.25, 0, 0], atol=1e-15)
    # frame 2: bone 0 turns 90 degrees about z about joint 0; bone 1 turns with it
    R = euler_to_matrix([0, 0, np.pi / 2])
    c0 = s.handles[0]
    for b in range(2):
        A = s.transforms[2, b]
        np.testing.assert_allclose(A[:, :3], R, atol=1e-15)
        np.testing.assert_allclose(A[:, :3] @ c0 + A[:, 3], c0, atol=1e-15)


def _write_anim(d, rows):
    (d / "tiny_anim.txt").write_text(_fmt(rows) + "\n")


def test_point_rotations_are_relative_to_the_rest_orientation(tmp_path):
    j = write_scene(tmp_path)
    s0 = read_reference_scene(j)
    C = s0.handles * s0.scale + s0.center
    rest_e = [30.0, -20.0, 45.0]
    # frame 0 repeats the rest angles (rest pose); frame 1 has zero angles; frame 2 turns
    # 90 degrees about the rest frame's z axis
    rows = [[2, 3], list(C[0]), [0.0, 0.0, 0.0], list(C[1]), rest_e]
    rows += [list(C[0]), [0.0, 0.0, 0.0], list(C[1]), rest_e]
    rows += [list(C[0]), [0.0, 0.0, 0.0], list(C[1]), [0.0, 0.0, 0.0]]
    rows += [list(C[0]), [0.0, 0.0, 0.0], list(C[1]), [0.0, 0.0, 90.0]]
    _write_anim(tmp_path, rows)
    s = read_reference_scene(j)
    assert np.abs(s.rig_displacement(0)).max() < 1e-14
    Rr = euler_to_matrix(np.radians(rest_e))
    np.testing.assert_allclose(s.transforms[1, 1, :, :3], Rr.T, atol=1e-14)
    Rz = euler_to_matrix([0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(s.transforms[2, 1, :, :3], Rr.T @ Rr @ Rz @ Rr.T, atol=1e-14)
    c = s.handles[1]
    A = s.transforms[2, 1]
    np.testing.assert_allclose(A[:, :3] @ c + A[:, 3], c, atol=1e-14)


def test_bone_rotations_about_the_rest_frame_without_rest_inverse(tmp_path):
    j = write_scene(tmp_path, bones=True)
    s0 = read_reference_scene(j)
    C = s0.handles * s0.scale + s0.center
    rest_e = [10.0, 20.0, -35.0]
    rows = [[2, 2], list(C[0]), [0.0, 0.0, 0.0], rest_e, [0.0, 0.0, 0.0]]
    rows += [[0.0, 0.0, 0.0], list(C[0]), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    rows += [[0.0, 0.0, 90.0], list(C[0]), [0.0, 0.0, 90.0], [0.0, 0.0, 0.0]]
    _write_anim(tmp_path, rows)
    s = read_reference_scene(j)
    assert np.abs(s.rig_displacement(0)).max() < 1e-14  # zero angles: identity
    Rr = euler_to_matrix(np.radians(rest_e))
    Rz = euler_to_matrix([0.0, 0.0, np.pi / 2])
    # a single root bone: the root rotation (here 90 degrees) is ignored, as the reference
    for b in range(2):
        np.testing.assert_allclose(s.transforms[1, b, :, :3], Rr @ Rz @ Rr.T, atol=1e-14)


def test_several_root_bones_take_the_root_rotation(tmp_path):
    j = write_scene(tmp_path, bones=True)
    # a V: joint 1 -> joint 2 and joint 1 -> joint 3, two root bones
    _edit(tmp_path / "tiny.tgf", lambda t: t.replace("2 3 1 0 0 0", "1 3 1 0 0 0"))
    s0 = read_reference_scene(j)
    np.testing.assert_array_equal(s0.bone_parents, [-1, -1])
    C = s0.handles * s0.scale + s0.center
    root_e = [0.0, 45.0, 0.0]
    rows = [[2, 2], list(C[0]), root_e, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    rows += [[0.0, 0.0, 0.0], list(C[0]), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    rows += [[0.0, 0.0, 90.0], list(C[0] + [2.0, 0.0, 0.0]), [30.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    _write_anim(tmp_path, rows)
    s = read_reference_scene(j)
    assert np.abs(s.rig_displacement(0)).max() < 1e-14
    R_root = euler_to_matrix(np.radians(root_e))
    root_q = R_root @ euler_to_matrix([0.0, 0.0, np.pi / 2]) @ R_root.T
    q0 = euler_to_matrix([np.pi / 6, 0.0, 0.0])
    c0 = s.handles[0]
    for b, q in ((0, q0 @ root_q), (1, root_q)):
        A = s.transforms[1, b]
        np.testing.assert_allclose(A[:, :3], q, atol=1e-14)
        np.testing.assert_allclose(A[:, :3] @ c0 + A[:, 3], c0 + [2.0 / s.scale, 0, 0], atol=1e-14)


def test_uniformly_negative_tets_are_reoriented(tmp_path):
    j = write_scene(tmp_path)
    ref = read_reference_scene(j)
    X, T = _grid(2)
    T = T[:, [0, 2, 1, 3]]
    mesh = (tmp_path / "tiny.mesh").read_text().split("Tetrahedra")[0]
    (tmp_path / "tiny.mesh").write_text(mesh + "Tetrahedra\n%d\n%s\nEnd\n" % (len(T), _fmt([list(t + 1) + [1] for t in T])))
    s = read_reference_scene(j)
    assert s.reoriented and not ref.reoriented
    P = s.X[s.T]
    assert np.all(np.linalg.det(np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]], -1)) > 0)


# --------------------------------------------------------------------------- bad input


def test_missing_files_and_keys(tmp_path):
    j = write_scene(tmp_path)
    (tmp_path / "tiny.dmat").unlink()
    e = _raises(j, "tiny.dmat does not exist", file="tiny.json", key="weight_file")
    assert "weight_file" in str(e)
    write_scene(tmp_path)
    cfg = json.loads(j.read_text())
    del cfg["anim_file"]
    j.write_text(json.dumps(cfg))
    _raises(j, "missing key", file="tiny.json", key="anim_file")
    j.write_text("{not json")
    _raises(j, "invalid JSON", file="tiny.json")
    _raises(tmp_path / "nope.json", "does not exist", file="nope.json")
    cfg["anim_file"] = "tiny_anim.txt"
    cfg["pr"] = 0.5
    j.write_text(json.dumps(cfg))
    _raises(j, "must be strictly between -1 and 0.5", key="pr")


def test_weight_rows_and_columns(tmp_path):
    j = write_scene(tmp_path)
    W = np.ones((11, 2)) / 2
    (tmp_path / "tiny.dmat").write_text("2 11\n" + "\n".join(_floats(W.T)))
    _raises(j, "weights have 11 rows but the tet mesh tiny.mesh has 12 vertices", file="tiny.dmat")
    W = np.ones((12, 3)) / 3
    (tmp_path / "tiny.dmat").write_text("3 12\n" + "\n".join(_floats(W.T)))
    _raises(j, "weights have 3 columns but the handle file tiny.tgf has 2 point handles", file="tiny.dmat")
    (tmp_path / "tiny.dmat").write_text("3 12\n" + "\n".join(_floats(W.T)[:-1]))
    _raises(j, "35 values", file="tiny.dmat")


def test_handles_against_animation_header(tmp_path):
    j = write_scene(tmp_path)
    _edit(tmp_path / "tiny_anim.txt", lambda s: "3 3" + s[3:])
    _raises(j, "header says 3 handles but the handle file has 2 point handles", file="tiny_anim.txt")
    j = write_scene(tmp_path / "b", bones=True)
    _edit(tmp_path / "b" / "tiny_anim.txt", lambda s: "1 3" + s[3:])
    _raises(j, "header says 1 bones but the handle file has 2 bone edges", file="tiny_anim.txt")


@pytest.mark.parametrize("bones", [False, True])
def test_too_few_and_too_many_animation_numbers(tmp_path, bones):
    j = write_scene(tmp_path, bones=bones)
    anim = tmp_path / "tiny_anim.txt"
    good = anim.read_text()
    anim.write_text(good.rsplit(None, 1)[0])
    _raises(j, "too few numbers", file="tiny_anim.txt")
    anim.write_text(good + " 0.0\n")
    _raises(j, "too many numbers", file="tiny_anim.txt")
    anim.write_text(good.replace("2 3", "2 4", 1))
    _raises(j, "too few numbers", file="tiny_anim.txt")


@pytest.mark.parametrize(
    "file,old,new",
    [
        ("tiny.mesh", "\n10.0 20.0 30.0 1\n", "\nnan 20.0 30.0 1\n"),
        ("tiny.tgf", "1 10.0", "1 inf"),
        ("tiny.dmat", "\n1.0\n", "\nnan\n"),
        ("tiny_anim.txt", " 0.0 ", " nan "),
        ("tiny.obj", "v 10.0", "v -inf"),
    ],
)
def test_non_finite_values(tmp_path, file, old, new):
    j = write_scene(tmp_path)
    text = (tmp_path / file).read_text()
    assert old in text
    (tmp_path / file).write_text(text.replace(old, new, 1))
    _raises(j, "non-finite", file=file)


def test_indices_out_of_range(tmp_path):
    j = write_scene(tmp_path)
    mesh = tmp_path / "tiny.mesh"
    good = mesh.read_text()
    lines = good.split("Tetrahedra\n12\n")
    mesh.write_text(lines[0] + "Tetrahedra\n12\n99" + lines[1][lines[1].index(" "):])
    _raises(j, r"indices in Tetrahedra out of range \[1, 12\].*value 99", file="tiny.mesh")
    mesh.write_text(good.replace("Tetrahedra\n12\n", "Tetrahedra\n13\n"))
    _raises(j, "declares 13 elements", file="tiny.mesh")
    mesh.write_text(good)
    _edit(tmp_path / "tiny.obj", lambda s: s.replace("f 1//1", "f 9//1"))
    _raises(j, "face index 9 out of range", file="tiny.obj")
    jb = write_scene(tmp_path / "b", bones=True)
    _edit(tmp_path / "b" / "tiny.tgf", lambda s: s.replace("2 3 1 0 0 0", "2 7 1 0 0 0"))
    _raises(jb, r"indices in edges out of range \[1, 3\]", file="tiny.tgf")


def test_degenerate_and_inverted_tets(tmp_path):
    j = write_scene(tmp_path)
    X, T = _grid(2)
    mesh = tmp_path / "tiny.mesh"
    head = mesh.read_text().split("Tetrahedra")[0]

    def write(T):
        mesh.write_text(head + "Tetrahedra\n%d\n%s\nEnd\n" % (len(T), _fmt([list(t + 1) + [1] for t in T])))

    T1 = T.copy()
    T1[4] = T1[4][[1, 0, 2, 3]]  # one inverted tet among positive ones
    write(T1)
    _raises(j, r"1 of 12 rest tets .* 1 inverted\); first \(0-based tet index\): \[4\]", file="tiny.mesh")
    T2 = T.copy()
    T2[7, 3] = T2[7, 2]  # a repeated vertex: zero volume
    T2[9, 3] = T2[9, 1]
    write(T2)
    _raises(j, r"2 of 12 .*2 with ~zero volume.*\[7, 9\]", file="tiny.mesh")


def test_malformed_files(tmp_path):
    j = write_scene(tmp_path)
    _edit(tmp_path / "tiny.mesh", lambda s: s.replace("Vertices", "Vertexes"))
    _raises(j, "unknown MEDIT keyword 'Vertexes'", file="tiny.mesh")
    write_scene(tmp_path)
    _edit(tmp_path / "tiny.tgf", lambda s: s.replace("1 10.0", "1 ten"))
    _raises(j, "non-numeric value 'ten'", file="tiny.tgf")
    write_scene(tmp_path)
    (tmp_path / "tiny.dmat").write_text("0 0\n")
    _raises(j, "binary", file="tiny.dmat")


# --------------------------------------------------------------------------- shipped scenes

EXPECTED = {
    #          vertices tets handles frames kind
    "sphere": (67, 181, 2, 30, "points"),
    "elephant": (494, 1502, 24, 457, "bones"),
    "fish": (6142, 21708, 2, 180, "points"),
}


@pytest.fixture(scope="module")
def scenes():
    return {name: read_reference_scene(scene_json(name)) for name in EXPECTED}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_shipped_scene_counts(scenes, name):
    s = scenes[name]
    n, t, m, frames, kind = EXPECTED[name]
    assert s.X.shape == (n, 3) and s.T.shape == (t, 4)
    assert s.n_handles == m and s.weights.shape == (n, m)
    assert s.transforms.shape == (frames, m, 3, 4) and s.n_frames == frames
    assert s.kind == kind
    assert s.J.shape == (3 * n, 12 * m)
    assert s.T.min() == 0 and s.T.max() == n - 1
    assert not s.reoriented  # the MEDIT files are all positively oriented
    assert len(s.render_vertices) > 0 and s.render_faces.max() < len(s.render_vertices)


def test_shipped_scene_normalisation(scenes):
    e = scenes["elephant"]
    assert e.scale == pytest.approx(63.67, abs=0.01)
    assert len(e.handles) == 25 and e.bone_edges.shape == (24, 2)
    assert np.count_nonzero(e.bone_parents == -1) == 3
    for s in scenes.values():
        assert s.X.max() == pytest.approx(1.0)
        np.testing.assert_allclose((s.X.max(axis=0) + s.X.min(axis=0)) / 2, 0.0, atol=1e-12)
    assert scenes["sphere"].scale == pytest.approx(1.0)


@pytest.mark.parametrize("name", ["sphere", "fish", "elephant"])
def test_first_frame_is_the_rest_pose(scenes, name):
    # the fish's weights sum to one only to ~1e-6, so its rest pose is off by as much
    assert np.abs(scenes[name].rig_displacement(0)).max() < 2e-6


@pytest.mark.parametrize("name", list(EXPECTED))
def test_rotations_are_orthonormal(scenes, name):
    R = scenes[name].transforms[..., :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_handles_follow_their_animation(scenes):
    # a point handle's own position moves by its animated translation
    s = scenes["sphere"]
    tokens = (scene_json("sphere").parent / "sphere_anim.txt").read_text().split()
    a = np.array(tokens[2:], dtype=float)
    rest = a[:12].reshape(2, 6)
    anim = a[12:].reshape(30, 2, 6)
    for k in (0, 5, 29):
        for i in range(2):
            A = s.transforms[k, i]
            moved = A[:, :3] @ s.handles[i] + A[:, 3]
            np.testing.assert_allclose(moved, s.handles[i] + (anim[k, i, :3] - rest[i, :3]) / s.scale, atol=1e-12)


def test_elephant_stays_in_one_piece(scenes):
    e = scenes["elephant"]
    rest = np.ptp(e.X, axis=0)
    for k in range(0, e.n_frames, 7):
        x = e.rig_positions(k)
        ext = np.ptp(x, axis=0)
        assert np.all(ext < 1.5 * np.linalg.norm(rest)) and np.all(ext > 0.3 * rest.min())
        assert np.abs(x).max() < 3.0
