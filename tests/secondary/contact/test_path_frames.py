"""The path a start is checked along (``secondary/contact/frames.py``): the body's
translation or affine map first (on which no pair touches), then straight to the end;
and the start checks that use it (``CollisionFreeSteps._path_from``)."""

import numpy as np
import pytest

from secondary.contact.frames import AFFINE_MAX_DEFORMATION, PathFrame


def _cloud(n=200, seed=0):
    return np.random.default_rng(seed).uniform(-0.5, 0.5, (n, 3))


def _squash():
    return np.diag([1.15, 0.8, 1.1]) + 0.05 * np.array([[0, 1, 0], [0, 0, 0], [1, 0, 0]])


def test_a_translation_is_taken_out_whole():
    V0 = _cloud()
    V1 = V0 + np.array([0.3, -0.1, 0.2])
    path = PathFrame(V0, V1)
    assert path.shrink == 1.0
    assert np.allclose(V1 - path.start, 0.0, atol=1e-12)


def test_a_squash_is_taken_out_by_the_first_leg():
    """The first leg ends at the least-squares affine image of ``V0``; the second leg
    is what is left (a little motion no affine map has), far less than the moves less
    their translation; distances on the first leg shrink by at most ``shrink``."""
    V0 = _cloud()
    M, b = _squash(), np.array([0.1, -0.2, 0.05])
    wobble = 1e-3 * np.sin(7.0 * V0)
    V1 = V0 @ M + b + wobble
    path = PathFrame(V0, V1)
    assert path.kind == "affine"
    fit = np.linalg.lstsq(np.c_[V0, np.ones(len(V0))], V1, rcond=None)[0]
    assert np.allclose(path.start, V0 @ fit[:3] + fit[3], atol=1e-12)
    left = np.abs(V1 - path.start).max()
    translated = V1 - (V0 + 0.5 * (V1 - V0).max(axis=0) + 0.5 * (V1 - V0).min(axis=0))
    assert left < 0.05 * np.abs(translated).max()
    assert path.shrink == pytest.approx(1.0 - np.linalg.norm(fit[:3] - np.eye(3), 2))
    # every point of the first leg is an affine image of V0 no distance of which
    # shrinks by more than `shrink`
    i, j = np.triu_indices(len(V0), 1)
    d0 = np.linalg.norm(V0[i] - V0[j], axis=1)
    for t in np.linspace(0.0, 1.0, 11):
        Vt = V0 + t * (path.start - V0)
        assert np.all(np.linalg.norm(Vt[i] - Vt[j], axis=1) >= path.shrink * d0 - 1e-12)


def test_a_large_rotation_keeps_the_translate_frame():
    """Past ``AFFINE_MAX_DEFORMATION`` the map along the first leg could come near
    singular (a pair could almost touch on it): the path is the translate one."""
    V0 = _cloud()
    c, s = np.cos(np.pi / 2), np.sin(np.pi / 2)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert np.linalg.norm(R - np.eye(3), 2) > AFFINE_MAX_DEFORMATION
    path = PathFrame(V0, V0 @ R)
    assert path.kind == "translate" and path.shrink == 1.0


def test_a_crossing_is_found_on_the_second_leg():
    """A point that passes through a triangle while the whole body squashes: the first
    leg keeps it on its side (an affine image), so the second leg's CCD finds the
    crossing; the same point kept on its side is free."""
    ipctk = pytest.importorskip("ipctk")
    body = _cloud(60, seed=5) * 0.2 + [0.0, 0.0, 2.0]  # squashed with the pair
    tri = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    M = np.diag([1.1, 0.85, 0.9])
    faces = np.array([[0, 1, 2]], dtype=np.int32)
    V0 = np.vstack([tri, [[0.0, 0.0, 0.5]], body])
    mesh = ipctk.CollisionMesh(np.asfortranarray(V0), np.asfortranarray(ipctk.edges(faces)),
                               faces)
    ccd = ipctk.TightInclusionCCD(1e-6, 100000, 0.8)
    for end_z, crosses in ((-0.3, True), (0.2, False)):
        V1 = V0 @ M
        V1[3] = [0.0, 0.0, end_z]
        path = PathFrame(V0, V1)
        assert path.kind == "affine"
        assert path.start[3, 2] > 0.0  # the first leg keeps the point above
        cand = ipctk.Candidates()
        cand.build(mesh, path.start, V1, 0.0)
        t = cand.compute_collision_free_stepsize(mesh, path.start, np.asfortranarray(V1), 0.0, ccd)
        assert (t < 1.0) == crosses


def test_a_start_whose_affine_leg_dips_under_the_ground_is_checked_along_the_translation():
    """The first leg's end is checked against the ground like the path's end: where the
    affine image of where the last step ended dips under it (feet resting on the floor
    as the body squashes), the start is checked along the translate path instead; else
    along the affine one, with the least distance shrunk by the map's bound."""
    pytest.importorskip("ipctk")
    from secondary.contact import steps

    class _Ground:
        normal, height = np.array([0.0, 1.0, 0.0]), 0.0

        def heights(self, V):
            return V @ self.normal - self.height

    V0 = _cloud(seed=2) + [0.0, 1.0, 0.0]
    M = np.diag([1.0, 1.3, 1.0])

    class _Steps(steps.CollisionFreeSteps):
        def __init__(self):
            self.d_hat, self.nb, self.ground = 1e-3, len(V0), _Ground()
            self._ground_on = np.ones(len(V0), dtype=bool)
            self.stats = {"broad_phase_seconds": 0.0, "ccd_seconds": 0.0}
            self.seen = []

        def _path_bound(self, A, B, pieces, clear=None):
            self.seen.append((A, clear))
            return 1.0  # no pair on the way: only the ground and the legs decide

    for drop, kind in ((-0.8, "translate"), (-0.2, "affine")):
        V1 = V0 @ M + [0.0, drop, 0.0]
        V1[:, 1] = np.maximum(V1[:, 1], 0.05)  # the end above the ground
        affine = PathFrame(V0, V1)
        assert affine.kind == "affine"
        assert (affine.start[:, 1].min() < 0.0) == (kind == "translate")
        s = _Steps()
        assert s._path_from(V0, V1, 0.01)
        start, clear = s.seen[-1]
        want = PathFrame(V0, V1, affine=(kind == "affine"))
        assert np.array_equal(start, want.start) and clear == 0.01 * want.shrink
