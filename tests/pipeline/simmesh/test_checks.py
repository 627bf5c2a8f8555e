"""Orientation fix-up and the degenerate-tet check of sim meshes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from pipeline.errors import InputError
from pipeline.simmesh import check_tets, orient_tets, signed_volumes, voxel_tet_mesh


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


def _decisions(vol):
    """What every check decides on these volumes, at the tolerance in force and at the
    1e-10 the reference-scene reader used before."""
    from secondary.mesh import DEGENERATE_RTOL, degenerate_tets, nonpositive_tets

    return [(degenerate_tets(vol, r).tolist(), nonpositive_tets(vol, r).tolist())
            for r in (DEGENERATE_RTOL, 1e-10, 1e-4)]


@pytest.mark.parametrize("name", ["sphere", "elephant", "fish"])
def test_degenerate_tolerance_leaves_the_reference_scenes_alone(name):
    from pipeline.reference.scene import read_reference_scene
    from tests.conftest import require_asset

    scene = read_reference_scene(require_asset("complementary-dynamics-cpp", name, f"{name}.json"))
    vol = signed_volumes(scene.X, scene.T)
    assert not scene.reoriented and np.all(vol > 0)
    # no tet is near any of the tolerances: the smallest is 1.7e-3 of the mean (fish)
    assert vol.min() > 1e-3 * vol.mean()
    assert _decisions(vol) == [([], [])] * 3


def test_degenerate_tolerance_leaves_voxel_lattices_alone():
    from pipeline.demo.character import build_demo_character

    demo = build_demo_character()  # the bundled demo shot's surface at its resolution
    faces = demo.face_vertex_indices.reshape(-1, 3)
    X, T = voxel_tet_mesh(demo.points, faces, 14)
    vol = signed_volumes(X, T)
    # every Kuhn tet of a lattice has the same volume, up to round-off
    np.testing.assert_allclose(vol, vol.mean(), rtol=1e-9)
    assert _decisions(vol) == [([], [])] * 3
