"""Property-based tests of mesh and rig validation (hypothesis): whatever arrays come in
(NaN, inf, huge or coincident points, indices out of range, wrong shapes, degenerate
tets, empty regions), the sim-mesh builders and the rig functions either succeed or
raise a ValueError (InputError is one) with a message, never another exception."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from pipeline.simmesh import check_tets, embed, transfer_weights, voxel_tet_mesh
from rigs import harmonic_weights, lbs_jacobian
from secondary.surface import SurfaceMesh
from secondary.tetmesh import TetMesh

SETTINGS = settings(max_examples=120, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

coords = st.one_of(st.floats(-10, 10), st.sampled_from([0.0, 1.0, np.nan, np.inf, 1e300]))


def points(n_min=0, n_max=10, width=3):
    return st.integers(n_min, n_max).flatmap(
        lambda n: hnp.arrays(np.float64, (n, width), elements=coords))


def cells(width, n_max=12):
    return st.integers(0, 6).flatmap(lambda k: hnp.arrays(
        np.int64, (k, width), elements=st.integers(-2, n_max)))


def _refused_or_fine(fn, *args, **kwargs):
    try:
        with np.errstate(all="ignore"):
            return fn(*args, **kwargs)
    except ValueError as err:
        assert str(err), f"{fn.__name__} raised an empty {type(err).__name__}"
        return None


@SETTINGS
@given(points(), cells(3), st.integers(-1, 6))
def test_the_voxel_mesh_of_any_surface(V, F, resolution):
    out = _refused_or_fine(voxel_tet_mesh, V, F, resolution)
    if out is not None:
        X, T = out
        assert np.all(np.isfinite(X)) and T.min() >= 0 and T.max() < len(X)


@SETTINGS
@given(points(4, 10), cells(4, 10))
def test_tet_meshes_and_their_checks(X, T):
    _refused_or_fine(check_tets, X, T)
    mesh = _refused_or_fine(TetMesh, X, T)
    if mesh is not None:
        assert np.all(np.isfinite(mesh.X))


@SETTINGS
@given(points(0, 10), cells(3, 10))
def test_surface_meshes(V, F):
    _refused_or_fine(SurfaceMesh, V, F)


@SETTINGS
@given(points(0, 8), st.integers(0, 9), st.integers(0, 3), st.data())
def test_the_lbs_jacobian(X, n, m, data):
    W = data.draw(hnp.arrays(np.float64, (n, m), elements=coords))
    _refused_or_fine(lbs_jacobian, X, W)


def _box():
    from tests.conftest import box_tets

    return box_tets(2, 1, 1)


@SETTINGS
@given(st.lists(st.lists(st.integers(-2, 14), max_size=4), max_size=4))
def test_harmonic_weights_of_any_handle_regions(regions):
    X, T = _box()
    W = _refused_or_fine(harmonic_weights, X, T, [np.asarray(r, dtype=np.int64)
                                                  for r in regions])
    if W is not None:
        assert W.shape == (len(X), len(regions)) and np.all(np.isfinite(W))


@SETTINGS
@given(points(0, 8), st.integers(0, 3), st.data())
def test_weight_transfer_and_embedding_of_any_render_points(P, m, data):
    X, T = _box()
    Wr = data.draw(hnp.arrays(np.float64, (len(P), m), elements=coords))
    W = _refused_or_fine(transfer_weights, P, Wr, X, T=T)
    if W is not None:
        assert np.all(np.isfinite(W))
    _refused_or_fine(embed, X, T, P)
