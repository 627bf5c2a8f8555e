"""Subspace bases: the rig constraint holds exactly, the metric, the mode count limits,
the constrained eigensolver, the clusters."""

import numpy as np
import pytest

from secondary import ARAP, SolverSettings
from secondary.subspace import (CONSTRAINT_TOLERANCE, SubspaceError, SubspaceSpec,
                                build_subspace, constraint_matrix)
from secondary.subspace import constrained_eigs
from secondary.subspace.clusters import cluster_tets
from secondary.subspace.eigenmodes import free_dimension
from tests.secondary.subspace.helpers import bar

MATERIAL = ARAP(k=4e4)


def _relative(C, B):
    return np.linalg.norm(C @ B) / (np.linalg.norm(C, 2) * np.linalg.norm(B, 2))


@pytest.mark.parametrize("leaking", [False, True])
@pytest.mark.parametrize("kind,constraint", [("skinning_eigenmodes", "basis"),
                                             ("skinning_eigenmodes", "weights"),
                                             ("linear_modes", "basis")])
def test_basis_keeps_the_constraint_and_is_mass_orthonormal(kind, constraint, leaking):
    mesh, J = bar(6, 3, 3, width=0.9)  # thick enough to have interior vertices
    settings = SolverSettings(time_step=1 / 24, momentum_leaking=leaking)
    spec = SubspaceSpec(type=kind, modes=8, clusters=20, constraint=constraint)
    sub = build_subspace(mesh, J, settings, spec, MATERIAL)
    C, M, _ = constraint_matrix(mesh, J, settings)
    B = sub.matrix()
    assert B.shape == (mesh.n_dofs, sub.dim)
    assert _relative(C, B) < CONSTRAINT_TOLERANCE
    assert sub.constraint_residual < CONSTRAINT_TOLERANCE
    assert np.allclose(B.T @ (M @ B), np.eye(sub.dim), atol=1e-10)
    if kind == "skinning_eigenmodes":
        assert sub.dim == 3 * sub.Y.shape[1] <= 12 * 8
        assert sub.n_clusters == 20
        # the modes themselves: mass-orthonormal, eigenvalues ascending and positive
        assert np.all(np.diff(sub.eigenvalues) >= -1e-12) and sub.eigenvalues[0] > 0


def test_leaking_changes_the_basis():
    mesh, J = bar(6, 3, 3, width=0.9)
    a, b = (build_subspace(mesh, J, SolverSettings(time_step=0.04, momentum_leaking=leak),
                           SubspaceSpec(modes=4, clusters=5), MATERIAL) for leak in (False, True))
    # each satisfies its own constraint and not the other's
    C_plain = constraint_matrix(mesh, J, SolverSettings(time_step=0.04))[0]
    assert _relative(C_plain, b.matrix()) > 1e-6
    with pytest.raises(SubspaceError, match="constraint"):
        b.check_constraint(C_plain)
    assert a.check_constraint(C_plain) < CONSTRAINT_TOLERANCE


@pytest.mark.parametrize("constraint", ["basis", "weights"])
def test_too_many_modes_is_a_clear_error(constraint):
    mesh, J = bar()
    settings = SolverSettings(time_step=1 / 24)
    C, _, _ = constraint_matrix(mesh, J, settings)
    free = free_dimension(mesh, C, "vertex" if constraint == "basis" else "weights")
    with pytest.raises(SubspaceError, match=f"at most {free}"):
        build_subspace(mesh, J, settings, SubspaceSpec(modes=free + 1, constraint=constraint),
                       MATERIAL)
    # all of them span exactly the constrained displacements (3n - rank C)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=free, clusters=10 ** 6,
                                                         constraint=constraint), MATERIAL)
    assert sub.dim == mesh.n_dofs - np.linalg.matrix_rank(C)
    assert sub.n_clusters == mesh.n_tets


def test_with_leaking_the_basis_constraint_spans_what_the_weight_constraint_pins():
    """Momentum leaking on a mesh with few interior vertices: the authors' conditions on
    each weight pin the interior, the per-column conditions leave the whole null space."""
    mesh, J = bar(4, 3, 3, width=0.9)
    settings = SolverSettings(time_step=1 / 24, momentum_leaking=True)
    C, _, _ = constraint_matrix(mesh, J, settings)
    null = mesh.n_dofs - np.linalg.matrix_rank(C)
    dims = {}
    for constraint, conditions in (("basis", "vertex"), ("weights", "weights")):
        spec = SubspaceSpec(modes=free_dimension(mesh, C, conditions), clusters=10,
                            constraint=constraint)
        dims[constraint] = build_subspace(mesh, J, settings, spec, MATERIAL).dim
    assert dims["basis"] == null
    assert dims["weights"] < null


def test_lanczos_and_dense_eigensolvers_agree(monkeypatch):
    mesh, J = bar(8, 3, 3)
    settings = SolverSettings(time_step=1 / 24, momentum_leaking=True)
    spec = SubspaceSpec(modes=6, clusters=4)
    dense = build_subspace(mesh, J, settings, spec, MATERIAL)
    monkeypatch.setattr(constrained_eigs, "DENSE_LIMIT", 10)
    lanczos = build_subspace(mesh, J, settings, spec, MATERIAL)
    assert np.allclose(dense.eigenvalues, lanczos.eigenvalues, rtol=1e-8)
    # the same subspace (the modes may differ by sign)
    B1, B2 = dense.matrix(), lanczos.matrix()
    _, M, _ = constraint_matrix(mesh, J, settings)
    P = B1 @ (B1.T @ (M @ B2))
    assert np.linalg.norm(P - B2) < 1e-6 * np.linalg.norm(B2)


def test_clusters_are_deterministic_and_cover_every_tet():
    mesh, J = bar(6, 2, 2)
    sub = build_subspace(mesh, J, SolverSettings(time_step=0.04), SubspaceSpec(modes=6,
                                                                              clusters=12),
                         MATERIAL)
    again = cluster_tets(mesh.T, sub.weights, sub.eigenvalues, 12, seed=0)
    assert np.array_equal(sub.labels, again)
    assert sorted(np.unique(sub.labels)) == list(range(sub.n_clusters))
    other = cluster_tets(mesh.T, sub.weights, sub.eigenvalues, 12, seed=1)
    assert other.shape == (mesh.n_tets,)
    assert np.array_equal(cluster_tets(mesh.T, sub.weights, sub.eigenvalues, 10 ** 6),
                          np.arange(mesh.n_tets))
