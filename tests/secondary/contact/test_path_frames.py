"""The frames a start path is checked in (``secondary/contact/frames.py``): the path less
the body's translation, or less its affine map, whose pairs touch where the world path's
do, and the ground checked along the affine path's curved world path."""

import numpy as np
import pytest

from secondary.contact.frames import AFFINE_MAX_DEFORMATION, PathFrame


def _cloud(n=200, seed=0):
    return np.random.default_rng(seed).uniform(-0.5, 0.5, (n, 3))


def _world(path, M, b, V0, t):
    """The affine frame's world path at ``t``: ``z(t) M(t) + t b``."""
    z = path.start + t * (path.end - path.start)
    return z @ (np.eye(3) + t * (M - np.eye(3))) + t * b


def test_a_translation_is_taken_out_whole():
    V0 = _cloud()
    V1 = V0 + np.array([0.3, -0.1, 0.2])
    path = PathFrame(V0, V1)
    assert np.allclose(path.end - path.start, 0.0, atol=1e-12)
    assert np.array_equal(path.end, V1)


def test_a_squash_is_taken_out_and_the_world_path_ends_where_the_step_does():
    V0 = _cloud()
    M = np.diag([1.15, 0.8, 1.1]) + 0.05 * np.array([[0, 1, 0], [0, 0, 0], [1, 0, 0]])
    b = np.array([0.1, -0.2, 0.05])
    wobble = 1e-3 * np.sin(7.0 * V0)  # a little motion no affine map has
    V1 = V0 @ M + b + wobble
    path = PathFrame(V0, V1)
    assert path.kind == "affine"
    assert np.array_equal(path.start, V0)
    moved = V1 - (V0 + 0.5 * (V1 - V0).max(axis=0) + 0.5 * (V1 - V0).min(axis=0))
    assert np.abs(path.end - path.start).max() < 0.05 * np.abs(moved).max()
    fit = np.linalg.lstsq(np.c_[V0, np.ones(len(V0))], V1, rcond=None)[0]
    assert np.allclose(_world(path, fit[:3], fit[3], V0, 1.0), V1, atol=1e-12)
    assert np.allclose(_world(path, fit[:3], fit[3], V0, 0.0), V0, atol=1e-12)


def test_a_large_rotation_keeps_the_translate_frame():
    """Past ``AFFINE_MAX_DEFORMATION`` the map along the path could come near singular:
    the path is checked less its translation only."""
    V0 = _cloud()
    c, s = np.cos(np.pi / 2), np.sin(np.pi / 2)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert np.linalg.norm(R - np.eye(3), 2) > AFFINE_MAX_DEFORMATION
    assert PathFrame(V0, V0 @ R).kind == "translate"


def test_the_ground_is_checked_along_the_curved_world_path():
    """Two points above a plane at both ends of the affine frame's path can dip below it
    in between (the world path is quadratic in t): the least height is the path's own,
    against a dense sampling of it."""
    rng = np.random.default_rng(3)
    V0 = _cloud(2000, seed=1) + [0.0, 1.0, 0.0]
    M = np.eye(3) + np.array([[0.0, 0.3, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    b = np.zeros(3)
    # moves no affine map has, along x: M turns them into height on the way
    V1 = V0 @ M + b + np.c_[0.3 * rng.choice([-1.0, 1.0], len(V0)), np.zeros((len(V0), 2))]
    path = PathFrame(V0, V1)
    assert path.kind == "affine"
    fit = np.linalg.lstsq(np.c_[V0, np.ones(len(V0))], V1, rcond=None)[0]
    n, h = np.array([0.0, 1.0, 0.0]), 0.3
    rows = np.arange(len(V0))
    ts = np.linspace(0.0, 1.0, 2001)
    sampled = np.min([_world(path, fit[:3], fit[3], V0, t) @ n - h for t in ts], axis=0)
    low = path.lowest_heights(n, h, rows)
    assert np.all(low <= sampled + 1e-12)
    assert np.allclose(low, sampled, atol=1e-6)
    dips = np.flatnonzero(sampled < np.minimum(V1 @ n - h, V0 @ n - h) - 1e-4)
    assert len(dips)  # the case the ends alone would miss
    assert np.array_equal(path.end_heights(n, h, rows), V1 @ n - h)


def test_a_crossing_is_found_in_the_affine_frame():
    """A point that passes through a triangle while the whole body squashes: the CCD
    of the frame's straight path finds the crossing (its pairs touch where the world
    path's do), and the same point kept on its side is free."""
    ipctk = pytest.importorskip("ipctk")
    body = _cloud(60, seed=5) * 0.2 + [0.0, 0.0, 2.0]  # far from the pair, squashed too
    tri = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    M = np.diag([1.1, 0.85, 0.9])
    faces = np.array([[0, 1, 2]], dtype=np.int32)
    mesh = ipctk.CollisionMesh(np.asfortranarray(np.vstack([tri, [[0.0, 0.0, 0.5]], body])),
                               np.asfortranarray(ipctk.edges(faces)), faces)
    ccd = ipctk.TightInclusionCCD(1e-6, 100000, 0.8)
    for end_z, crosses in ((-0.3, True), (0.2, False)):
        V0 = np.vstack([tri, [[0.0, 0.0, 0.5]], body])
        V1 = V0 @ M
        V1[3] = [0.0, 0.0, end_z]
        path = PathFrame(V0, V1)
        assert path.kind == "affine"
        cand = ipctk.Candidates()
        cand.build(mesh, path.start, path.end, 0.0)
        t = cand.compute_collision_free_stepsize(mesh, path.start, path.end, 0.0, ccd)
        assert (t < 1.0) == crosses
