"""Signed volumes, orientation and the degenerate-tet rule of the mesh kit."""

import numpy as np
import pytest

from secondary.mesh import (DEGENERATE_RTOL, degenerate_tets, degenerate_threshold,
                            nonpositive_tets, orient_tets, orient_to_majority, signed_volumes)
from tests.conftest import box_tets

UNIT = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])


def test_unit_tet_and_its_mirror():
    assert signed_volumes(UNIT, np.array([[0, 1, 2, 3]]))[0] == pytest.approx(1 / 6)
    assert signed_volumes(UNIT, np.array([[0, 2, 1, 3]]))[0] == pytest.approx(-1 / 6)


def test_volumes_follow_affine_maps(rng):
    X, T = box_tets(2, 3, 1, size=(2.0, 3.0, 0.5))
    vol = signed_volumes(X, T)
    assert np.all(vol > 0) and vol.sum() == pytest.approx(3.0)
    A = rng.normal(size=(3, 3))
    mapped = signed_volumes(X @ A.T + rng.normal(size=3), T)
    np.testing.assert_allclose(mapped, np.linalg.det(A) * vol, rtol=1e-10)


def test_orient_tets_makes_every_volume_positive(rng):
    X, T = box_tets(2, 2, 2)
    X = X + 0.05 * rng.uniform(-1, 1, X.shape)
    flipped = T.copy()
    flip = rng.random(len(T)) < 0.5
    flipped[flip] = flipped[flip][:, [1, 0, 2, 3]]
    assert np.count_nonzero(signed_volumes(X, flipped) < 0) == flip.sum() > 0
    fixed = orient_tets(X, flipped)
    assert fixed.dtype == np.int64 and fixed is not flipped
    assert np.all(signed_volumes(X, fixed) > 0)
    np.testing.assert_array_equal(np.sort(fixed, axis=1), np.sort(T, axis=1))
    np.testing.assert_array_equal(fixed[~flip], T[~flip])  # positive tets untouched
    np.testing.assert_array_equal(orient_tets(X, fixed), fixed)


def test_orient_to_majority_flips_all_or_none():
    X, T = box_tets(1, 1, 1)
    vol = signed_volumes(X, T)
    same, v, flipped = orient_to_majority(T, vol)
    assert not flipped and same is T and np.array_equal(v, vol)
    mirrored = T[:, [0, 2, 1, 3]]
    mirrored[0] = T[0]  # one tet against the (negative) majority
    out, v, flipped = orient_to_majority(mirrored, signed_volumes(X, mirrored))
    assert flipped
    np.testing.assert_allclose(v, signed_volumes(X, out))
    # the one that disagreed is still inverted, so a caller can refuse it
    np.testing.assert_array_equal(nonpositive_tets(v), [0])
    assert np.all(v[1:] > 0)


def test_degenerate_and_nonpositive_tets():
    X, T = box_tets(1, 1, 2)
    X = np.vstack([X, [[0.3, 0.3, 0.0]]])
    n = len(X) - 1
    T = np.vstack([T, [[0, 1, 2, n]],  # flat: four points in z = 0
                   [[0, 0, 1, 2]],  # a repeated vertex
                   T[:1, [1, 0, 2, 3]]])  # inverted, not flat
    vol = signed_volumes(X, T)
    np.testing.assert_array_equal(degenerate_tets(vol), [12, 13])
    np.testing.assert_array_equal(nonpositive_tets(vol), [12, 13, 14])
    # relative to the mean: the same at any scale
    for s in (1e-6, 1e6):
        np.testing.assert_array_equal(degenerate_tets(signed_volumes(s * X, T)), [12, 13])
    # a tet at 1e-6 of the mean is degenerate for rtol 1e-4, not for the default
    v = np.ones(10)
    v[3] = 1e-6
    assert degenerate_tets(v).size == 0
    np.testing.assert_array_equal(degenerate_tets(v, rtol=1e-4), [3])


def test_threshold_is_relative_to_the_mean_measure():
    assert degenerate_threshold(np.array([-2.0, 4.0])) == pytest.approx(3.0 * DEGENERATE_RTOL)
    tiny = np.finfo(float).tiny
    assert degenerate_threshold(np.zeros(0)) == DEGENERATE_RTOL * tiny
    np.testing.assert_array_equal(degenerate_tets(np.zeros(3)), [0, 1, 2])
    assert DEGENERATE_RTOL == 1e-12
