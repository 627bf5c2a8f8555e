import numpy as np
import pytest

from secondary.tetmesh import TetMesh
from tests.conftest import box_tets


def test_volumes_and_affine_deformation_gradient(rng):
    X, T = box_tets(3, 2, 2, size=(3.0, 2.0, 1.0))
    mesh = TetMesh(X, T)
    assert np.all(mesh.volumes > 0)
    assert mesh.volumes.sum() == pytest.approx(6.0)
    A = rng.normal(size=(3, 3))
    b = rng.normal(size=3)
    x = X @ A.T + b
    F = mesh.deformation_gradients(x)
    np.testing.assert_allclose(F, np.broadcast_to(A, F.shape), atol=1e-12)
    # the sparse operator agrees, in row-major vec(F)
    np.testing.assert_allclose((mesh.gradient_operator @ x.ravel()).reshape(-1, 3, 3), F,
                               atol=1e-12)


def test_surface_of_a_box():
    X, T = box_tets(2, 2, 2)
    mesh = TetMesh(X, T)
    F = mesh.surface_faces
    assert len(F) == 6 * 2 * 2 * 2  # six sides of 2x2 squares, two triangles each
    # outward: the divergence theorem gives the volume
    P = X[F]
    vol = np.sum(np.einsum("fi,fi->f", P[:, 0], np.cross(P[:, 1], P[:, 2]))) / 6.0
    assert vol == pytest.approx(1.0)
    assert len(mesh.surface_vertices) == 27 - 1


def test_laplacian_kills_constants_and_is_psd():
    X, T = box_tets(2, 2, 2)
    L = TetMesh(X, T).laplacian.toarray()
    np.testing.assert_allclose(L @ np.ones(len(X)), 0, atol=1e-12)
    np.testing.assert_allclose(L, L.T, atol=1e-14)
    assert np.linalg.eigvalsh(L).min() > -1e-12


@pytest.mark.parametrize("breakage", ["flat", "inverted", "nan", "index"])
def test_bad_rest_tets_are_named(breakage):
    X, T = box_tets(1, 1, 1)
    X = X.copy()
    T = T.copy()
    if breakage == "flat":
        X[:, 2] = 0.0
        match = "zero-volume"
    elif breakage == "inverted":
        T[0] = T[0][[1, 0, 2, 3]]
        match = "inverted"
    elif breakage == "nan":
        X[3, 1] = np.nan
        match = "NaN"
    else:
        T[2, 1] = 99
        match = "indices"
    with pytest.raises(ValueError, match=match):
        TetMesh(X, T)
