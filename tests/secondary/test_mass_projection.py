"""The "mass" projection of the incremental potential's Hessian: below
MASS_EIGH_FRACTION of candidate elements each candidate's eigenvalues are floored at
minus its mass share (12 x 12 eigendecompositions); above it the candidates take the
material's PSD projection. Either way the elements the mass carries stay exact, the sum
is positive definite, and the compiled and numpy paths agree."""

import numpy as np
import pytest

from secondary import kernels
from secondary.body import make_body
from secondary.incremental_potential import IncrementalPotential, candidate_elements
from secondary.materials import ARAP
from secondary.tetmesh import TetMesh
from secondary.tolerances import MASS_EIGH_FRACTION, MASS_FLOOR_MARGIN
from tests.conftest import box_tets

PATH_RTOL = 1e-9  # compiled vs numpy element Hessians, relative to their largest entry


#: the rig's height scale: 0.2 squashes the soft box flat (nearly every element a
#: candidate), 0.9 leaves only the tets of the corner it pushes through the body
SQUASHED, CORNER = 0.2, 0.9


def _potential(height: float, h: float = 1.0 / 24.0):
    """A soft ARAP box (k = 1e4 Pa) whose rig scales its height by ``height``, shears it
    and pushes one corner into it."""
    X, T = box_tets(4, 2, 2, size=(1.0, 0.5, 0.5))
    mesh = TetMesh(X, T)
    body = make_body(mesh, ARAP(k=1e4), density=1000.0)
    P = IncrementalPotential(body.elastic, X.ravel(), body.M, element_mass=body.element_mass)
    squash = X * [1.0, height, 1.0] + X[:, [1]] * [0.6, 0.0, 0.0]
    squash[0] += 0.5
    u_r = (squash - X).ravel()
    P.begin_step(h, u_r, u_r, np.zeros(mesh.n_dofs))
    return P, mesh


def _element_parts(P, u):
    h = P.h
    x = P.X + P.u_r + u
    exact = P.elastic.element_hessians(x, project=False) * h * h
    psd = P.elastic.element_hessians(x, project=True) * h * h
    floor = -(1.0 - MASS_FLOOR_MARGIN) * P.element_mass
    return exact, psd, floor


@pytest.mark.parametrize("height", [SQUASHED, CORNER])
def test_the_mass_projection_is_exact_where_the_mass_carries_the_element(height, rng):
    """Above the fraction (the body squashed flat) the candidates take the PSD
    projection; below it (one corner pushed in) every element's eigenvalues are floored
    at minus its mass share. Both: the elements that are not candidates stay exact, and
    the sum is positive definite."""
    P, mesh = _potential(height)
    u = 1e-3 * rng.normal(size=mesh.n_dofs)
    exact, psd, floor = _element_parts(P, u)
    cand = candidate_elements(np.ascontiguousarray(exact), floor)
    H = P.hessian(u, project="mass").toarray()
    Ke = exact.copy()
    if len(cand) > MASS_EIGH_FRACTION * mesh.n_tets:
        Ke[cand] = psd[cand]
    else:  # every element's eigenvalues floored (what the candidates skip is unchanged)
        w, V = np.linalg.eigh(exact)
        Ke = np.einsum("tij,tj,tkj->tik", V, np.maximum(w, floor[:, None]), V)
    expected = P.elastic.assembler.assemble(Ke, diagonal=P.m).toarray()
    np.testing.assert_allclose(H, expected, rtol=0, atol=1e-10 * np.abs(expected).max())
    assert np.linalg.eigvalsh(H).min() > 0.0


def test_the_squashed_body_is_past_the_fraction_and_the_pushed_corner_is_not():
    """The cases of the test above are on both sides of MASS_EIGH_FRACTION (so that it
    tests both branches)."""
    fractions = []
    for height in (CORNER, SQUASHED):
        P, mesh = _potential(height)
        exact, _, floor = _element_parts(P, np.zeros(mesh.n_dofs))
        cand = candidate_elements(np.ascontiguousarray(exact), floor)
        fractions.append(len(cand) / mesh.n_tets)
    assert fractions[0] <= MASS_EIGH_FRACTION < fractions[1]


@pytest.mark.parametrize("height", [SQUASHED, CORNER])
def test_the_mass_projection_is_the_same_on_both_kernel_paths(height, rng):
    pytest.importorskip("numba")
    u = None
    out = {}
    for name in ("numba", "numpy"):
        kernels.use_kernels(name)
        try:
            P, mesh = _potential(height)
            if u is None:
                u = 1e-3 * rng.normal(size=mesh.n_dofs)
            out[name] = P.hessian(u, project="mass").toarray()
        finally:
            kernels.use_kernels("auto")
    scale = np.abs(out["numpy"]).max()
    np.testing.assert_allclose(out["numba"], out["numpy"], rtol=0, atol=PATH_RTOL * scale)


def test_the_exact_hessian_is_reused_by_the_mass_projection_at_the_same_point(rng):
    """Newton asks for the mass projection right after the exact Hessian fails at the
    same iterate: the exact element Hessians are computed once (and the result is the
    same as computing them afresh)."""
    P, mesh = _potential(SQUASHED)
    u = 1e-3 * rng.normal(size=mesh.n_dofs)
    fresh = P.hessian(u, project="mass").toarray()
    calls = []
    inner = P.elastic.element_hessians

    def counted(x, project=True):
        calls.append(bool(project))
        return inner(x, project)

    P.elastic.element_hessians = counted
    try:
        P.hessian(u, project="none")
        again = P.hessian(u, project="mass").toarray()
    finally:
        del P.elastic.element_hessians
    assert calls.count(False) == 1
    np.testing.assert_array_equal(again, fresh)
