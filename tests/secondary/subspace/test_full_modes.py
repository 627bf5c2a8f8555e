"""Skinning eigenmodes with the full mesh's lowest constrained modes added
(``SubspaceSpec.full_modes``): the basis holds them exactly, with their energy, and
keeps the constraint and the metric; the cache key and the file check know them."""

import numpy as np
import pytest

from secondary import ARAP, ElasticEnergy, SolverSettings
from secondary.constraint import orthonormal_rows
from secondary.subspace import (CONSTRAINT_TOLERANCE, SubspaceError, SubspaceSpec,
                                build_subspace, constraint_matrix)
from secondary.subspace.constrained_eigs import constrained_lowest_modes
from secondary.subspace.storage import (SubspaceCacheError, _check_shapes, load_subspace,
                                        save_subspace)
from tests.secondary.subspace.helpers import bar

MATERIAL = ARAP(k=4e4)


def _modes(mesh, J, settings, k):
    C, M, ml = constraint_matrix(mesh, J, settings)
    K0 = ElasticEnergy(mesh, MATERIAL).hessian(mesh.X.ravel(), project=True)
    values, U = constrained_lowest_modes(K0, np.repeat(ml, 3), orthonormal_rows(C), k)
    return C, M, K0, values, U


@pytest.mark.parametrize("leaking", [False, True])
def test_the_basis_holds_the_lowest_full_modes_with_their_energy(leaking):
    """Pass: with ``full_modes=3`` the three lowest constrained modes of the bar lie in
    the basis (mass-norm residual of their projections <= 1e-9) and the basis's three
    lowest Ritz values are their eigenvalues (to 1e-9); ``C B = 0`` and ``B^T M B = I``
    hold. Without them (0) the modes are 6% to 64% outside the basis and its Ritz
    values 15% to 85% too high, which is what the test would see on a basis that
    dropped them."""
    mesh, J = bar(6, 3, 3, width=0.9)
    settings = SolverSettings(time_step=1 / 24, momentum_leaking=leaking)
    C, M, K0, values, U = _modes(mesh, J, settings, 3)
    for k in (3, 0):
        sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=4, clusters=10,
                                                             full_modes=k), MATERIAL)
        B = sub.matrix()
        assert np.linalg.norm(C @ B) / (np.linalg.norm(C, 2) * np.linalg.norm(B, 2)) \
            < CONSTRAINT_TOLERANCE
        assert np.allclose(B.T @ (M @ B), np.eye(sub.dim), atol=1e-10)
        E = U - B @ (B.T @ (M @ U))
        residual = np.sqrt(np.einsum("ij,ij->j", E, M @ E))
        Kr = B.T @ (K0 @ B)
        ritz = np.linalg.eigvalsh(0.5 * (Kr + Kr.T))[:3]
        if k:
            assert sub.Y.shape[1] <= 4 * 4 + 3 * 3
            assert residual.max() <= 1e-9
            assert np.allclose(ritz, values, rtol=1e-9)
        else:
            assert residual.max() > 0.05 and np.all(ritz > 1.1 * values)


def test_full_modes_keep_the_constraint_with_the_authors_weight_conditions():
    """Pass: with ``constraint="weights"`` (no projection of the skinning columns) the
    added fields are projected onto the per-column conditions, so ``C B = 0`` holds,
    with momentum leaking too, and the lowest mode is still in the basis."""
    mesh, J = bar(6, 3, 3, width=0.9)
    for leaking in (False, True):
        settings = SolverSettings(time_step=1 / 24, momentum_leaking=leaking)
        C, M, _, _, U = _modes(mesh, J, settings, 2)
        sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=4, clusters=10,
                                                             constraint="weights",
                                                             full_modes=2), MATERIAL)
        B = sub.matrix()
        assert sub.constraint_residual < CONSTRAINT_TOLERANCE
        assert np.allclose(B.T @ (M @ B), np.eye(sub.dim), atol=1e-10)
        E = U - B @ (B.T @ (M @ U))
        assert np.sqrt(np.einsum("ij,ij->j", E, M @ E)).max() <= 1e-9


def test_full_modes_are_checked_where_they_are_asked_for():
    """Pass: a negative, fractional or boolean count and full modes on linear modes are
    refused by the spec; asking for more than the constrained space holds, or without
    the material, is a SubspaceError naming full_modes."""
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="full_modes"):
            SubspaceSpec(full_modes=bad)
    with pytest.raises(ValueError, match="full_modes"):
        SubspaceSpec(type="linear_modes", full_modes=2)
    mesh, J = bar()
    settings = SolverSettings(time_step=1 / 24)
    with pytest.raises(SubspaceError, match="full_modes need the material"):
        build_subspace(mesh, J, settings, SubspaceSpec(modes=2, clusters=4, full_modes=2))
    with pytest.raises(SubspaceError, match="full_modes asked for"):
        build_subspace(mesh, J, settings, SubspaceSpec(modes=2, clusters=4,
                                                       full_modes=mesh.n_dofs), MATERIAL)


def test_the_cache_key_names_full_modes_only_when_asked_for(tmp_path):
    """Pass: the spec's digest fields leave ``full_modes`` out at 0 (the keys of
    subspaces from before it are unchanged: tests/pipeline/files/test_digest.py pins
    one) and name it otherwise, so the two bases get different keys; a saved basis with
    full modes loads back whole, and under a spec without them its extra columns are
    refused."""
    import pipeline.physics.subspace as physics

    plain, full = SubspaceSpec(modes=3, clusters=6), SubspaceSpec(modes=3, clusters=6,
                                                                 full_modes=2)
    assert "full_modes" not in dict(plain.digest_fields())
    assert dict(full.digest_fields())["full_modes"] == 2
    mesh, J = bar(4, 2, 2)
    settings = SolverSettings(time_step=1 / 24)
    keys = {physics.subspace_key(mesh, J, MATERIAL, settings, s) for s in (plain, full)}
    assert len(keys) == 2
    sub = build_subspace(mesh, J, settings, full, MATERIAL)
    assert sub.Y.shape[1] > 4 * 3
    path = tmp_path / "full.npz"
    save_subspace(sub, path, key="k")
    back = load_subspace(path, "k", mesh)
    assert np.array_equal(back.Y, sub.Y) and back.spec == full
    arrays = {"Y": sub.Y, "weights": sub.weights, "labels": sub.labels,
              "eigenvalues": sub.eigenvalues}
    with pytest.raises(SubspaceCacheError, match="0 full modes"):
        _check_shapes(path, plain, mesh.n_vertices, mesh.n_tets, arrays)
