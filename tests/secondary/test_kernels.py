"""The compiled element kernels (secondary/kernels) against the numpy definitions of
secondary/materials and against finite differences of themselves, for every material on
random, large, inverted, repeated and collapsed elements; the tet-level loops against
ElasticEnergy's numpy path; thread-count invariance; the kernel selection."""

import numpy as np
import pytest

from secondary import kernels
from secondary.elastic import ElasticEnergy, reference_gradients
from secondary.tetmesh import TetMesh
from tests.conftest import box_tets
from tests.secondary.test_materials import (KINDS, MATERIALS, deformations, fd_gradient,
                                            fd_hessian, rel_err, repeated_singular_values,
                                            stiffness)

pytest.importorskip("numba")
from secondary.kernels import tets  # noqa: E402

# Named tolerances
PATH_RTOL = 1e-10  # compiled vs numpy, relative to the stiffness (round-off of two orders)
GRAD_RTOL = 1e-6  # compiled stress vs central differences of the compiled energy
HESS_RTOL = 1e-6  # compiled exact Hessian vs central differences of the compiled stress
SVD_RTOL = 1e-13  # reconstruction and orthogonality of the compiled SVD

ALL_KINDS = KINDS + ["repeated"]


class Compiled:
    """A material's compiled kernels behind the Material methods (for the FD helpers)."""

    def __init__(self, material, t):
        self.material = material
        self.code, self.p1, self.p2 = kernels.kernel_material(material, t)

    def energy(self, F):
        return tets.batch_energy(np.ascontiguousarray(F), self.code, self.p1, self.p2)

    def gradient(self, F):
        return tets.batch_stress(np.ascontiguousarray(F), self.code, self.p1, self.p2)

    def hessian(self, F, project=True):
        return tets.batch_hessian(np.ascontiguousarray(F), self.code, self.p1, self.p2,
                                  project)


def elements(kind):
    return repeated_singular_values() if kind == "repeated" else deformations(kind)


@pytest.mark.parametrize("kind", ALL_KINDS)
@pytest.mark.parametrize("name", list(MATERIALS))
def test_compiled_densities_match_the_numpy_definitions(name, kind):
    material = MATERIALS[name]()
    F = elements(kind)
    c = Compiled(material, len(F))
    k = stiffness(material)
    scale = k * max(1.0, float(np.abs(F).max()) ** 3)
    assert np.abs(c.energy(F) - material.energy(F)).max() <= PATH_RTOL * scale
    assert rel_err(c.gradient(F), material.gradient(F), floor=k) <= PATH_RTOL * scale / k
    for project in (False, True):
        err = rel_err(c.hessian(F, project), material.hessian(F, project=project), floor=k)
        assert err <= PATH_RTOL * scale / k, f"{name} {kind} project={project}: {err:.2e}"


@pytest.mark.parametrize("name", list(MATERIALS))
def test_compiled_densities_on_collapsed_elements(name):
    """F = 0 and a rank-one F (a joint scaled to zero): finite, and as the numpy path."""
    material = MATERIALS[name]()
    F = np.stack([np.zeros((3, 3)), np.outer([1.0, 2.0, 3.0], [0.1, 0.2, 0.5])])
    c = Compiled(material, len(F))
    for project in (False, True):
        H = c.hessian(F, project)
        assert np.all(np.isfinite(H))
        np.testing.assert_allclose(H, material.hessian(F, project=project),
                                   atol=PATH_RTOL * stiffness(material) / 1e-8)
    np.testing.assert_allclose(c.energy(F), material.energy(F), atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", list(MATERIALS))
def test_compiled_derivatives_match_finite_differences(name, kind):
    material = MATERIALS[name]()
    F = deformations(kind)
    c = Compiled(material, len(F))
    k = stiffness(material)
    assert rel_err(c.gradient(F), fd_gradient(c, F), floor=1e-3 * k) < GRAD_RTOL
    assert rel_err(c.hessian(F, False), fd_hessian(c, F), floor=1e-3 * k) < HESS_RTOL
    Hp = c.hessian(F, True)
    assert np.linalg.eigvalsh(Hp).min() >= -1e-8 * k


def test_compiled_svd_contract():
    rng = np.random.default_rng(3)
    F = np.concatenate([deformations("inverted"), deformations("large"),
                        repeated_singular_values(), 1e-200 * rng.standard_normal((2, 3, 3)),
                        1e100 * rng.standard_normal((2, 3, 3))])
    U, S, Vt = tets.svd_batch(F)
    scale = np.abs(F).max(axis=(1, 2))[:, None, None]
    assert np.abs(U @ (S[:, :, None] * Vt) - F).max(axis=(1, 2)).max() <= SVD_RTOL * 10 * scale.max()
    np.testing.assert_allclose(np.linalg.det(U), 1.0, atol=SVD_RTOL * 10)
    np.testing.assert_allclose(np.linalg.det(Vt), 1.0, atol=SVD_RTOL * 10)
    assert np.all(S[:, 0] >= S[:, 1]) and np.all(S[:, 1] >= np.abs(S[:, 2]) * (1 - 1e-14))
    assert np.all((S[:, 2] < 0) == (np.linalg.det(F) < 0))


def _mesh_and_shape(rng):
    X, T = box_tets(3, 2, 2, size=(1.0, 0.6, 0.6))
    x = X + 0.15 * rng.normal(size=X.shape)
    x[0] = X[0] + np.array([0.6, 0.6, 0.6])  # inverts the tets at vertex 0
    return TetMesh(X, T), x.ravel()


@pytest.fixture
def numpy_then_restore():
    before = kernels.active_kernels()
    yield
    kernels.use_kernels(before)


@pytest.mark.parametrize("name", list(MATERIALS))
def test_elastic_energy_paths_agree(rng, name, numpy_then_restore):
    """ElasticEnergy on the compiled loops and on numpy, inverted elements included."""
    mesh, x = _mesh_and_shape(rng)
    E = ElasticEnergy(mesh, MATERIALS[name]())
    out = {}
    for path in ("numba", "numpy"):
        kernels.use_kernels(path)
        out[path] = (E.element_energies(x), E.gradient(x), E.element_hessians(x, False),
                     E.element_hessians(x, True))
    if name != "linear":
        assert len(E.inverted(x)) > 0
    k = stiffness(E.material)
    for a, b in zip(out["numba"], out["numpy"]):
        np.testing.assert_allclose(a, b, rtol=0, atol=PATH_RTOL * k * np.abs(b).max() / k)
    kernels.use_kernels("numba")
    Ef, g = E.energies_and_gradient(x)
    assert np.array_equal(Ef, out["numba"][0]) and np.array_equal(g, out["numba"][1])



def test_inverted_elements_paths_agree(rng, numpy_then_restore):
    """ElasticEnergy.inverted (the frame's count) compiled against numpy: from the rest
    shape, then from a reference shape that flattens some tets (not counted) and turns
    others inside out (counted from it, so the rig's own inversion is not)."""
    mesh, x = _mesh_and_shape(rng)
    E = ElasticEnergy(mesh, MATERIALS["arap"]())
    ref = mesh.X.copy()
    ref[1] = ref[mesh.T[np.flatnonzero((mesh.T == 1).any(axis=1))[0]][0]]  # flattens
    ref[5] = 2.0 * ref[5] - ref[6]  # pulls vertex 5 through its neighbours
    for reference in (None, ref.ravel()):
        flattened = E.set_reference(reference)
        assert (flattened == 0) if reference is None else (flattened > 0)
        got = {}
        for path in ("numba", "numpy"):
            kernels.use_kernels(path)
            got[path] = E.inverted(x)
        assert len(got["numpy"]) > 0
        assert np.array_equal(got["numba"], got["numpy"])

def test_the_inversion_free_step_paths_agree(rng, numpy_then_restore):
    """The largest step that inverts no element, compiled against numpy: with inverted
    elements (not constrained), a reference shape that flattens some (not counted) and
    steps that the bound cuts or leaves whole."""
    mesh, x = _mesh_and_shape(rng)
    E = ElasticEnergy(mesh, MATERIALS["neohookean"]())
    cut = 0
    for k in range(12):
        if k == 6:  # a reference shape that flattens the tets at vertex 1
            ref = mesh.X.copy()
            ref[1] = ref[mesh.T[np.flatnonzero((mesh.T == 1).any(axis=1))[0]][0]]
            assert E.set_reference(ref.ravel()) > 0
        dx = rng.normal(size=x.shape) * (1e-4 if k % 3 == 0 else 0.4)
        got = {}
        for path in ("numba", "numpy"):
            kernels.use_kernels(path)
            got[path] = E.max_feasible_step(x, dx)
        assert abs(got["numba"] - got["numpy"]) <= 1e-12, (k, got)
        cut += got["numpy"] < 1.0
    assert 0 < cut < 12


def test_results_do_not_depend_on_the_thread_count(rng):
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one thread only")
    mesh, x = _mesh_and_shape(rng)
    E = ElasticEnergy(mesh, MATERIALS["arap"]())
    before = kernels.kernel_threads()
    try:
        got = []
        for n in (1, 2):
            kernels.set_threads(n)
            got.append((E.energies_and_gradient(x), E.element_hessians(x, True)))
    finally:
        kernels.set_threads(before)
    (e1, g1), h1 = got[0]
    (e2, g2), h2 = got[1]
    assert np.array_equal(e1, e2) and np.array_equal(g1, g2) and np.array_equal(h1, h2)


def test_kernel_selection(numpy_then_restore, monkeypatch):
    assert kernels.use_kernels("numpy") == "numpy"
    assert kernels.active_kernels() == "numpy"
    assert kernels.use_kernels("auto") == "numba"
    with pytest.raises(ValueError, match="SECONDARY_KERNELS"):
        kernels.use_kernels("fortran")
    with pytest.raises(ValueError, match="at least 1"):
        kernels.set_threads(0)
    # where numba does not import: auto falls back to numpy, numba is an error
    from secondary.kernels import selection

    monkeypatch.setitem(selection._state, "numba", False)
    monkeypatch.setitem(selection._state, "numba_error", ImportError("no wheel"))
    assert kernels.use_kernels("auto") == "numpy"
    with pytest.raises(ImportError, match="no wheel"):
        kernels.use_kernels("numba")


def test_a_material_without_kernels_keeps_its_numpy_methods(rng):
    from secondary.materials import ARAP

    class Softer(ARAP):  # a subclass may change the energy: no kernel is assumed
        def energy(self, F):
            return 0.5 * super().energy(F)

    mesh, x = _mesh_and_shape(rng)
    E = ElasticEnergy(mesh, Softer(k=1.0))
    assert kernels.kernel_material(E.material, mesh.n_tets) is None
    assert not E.fused
    np.testing.assert_allclose(E.element_energies(x), 0.5 * ElasticEnergy(
        mesh, ARAP(k=1.0)).element_energies(x), rtol=1e-12)


def test_the_mass_projection_decomposes_only_the_elements_it_can_change(rng):
    """above_floor agrees with the eigenvalues: every element with an eigenvalue below
    the floor (plus the margin) is a candidate, and no element well above it is."""
    from secondary.incremental_potential import candidate_elements
    from secondary.tolerances import FLOOR_TEST_MARGIN

    A = rng.normal(size=(200, 12, 12))
    K = A @ A.transpose(0, 2, 1) / 12.0 - rng.uniform(0.0, 2.0, size=200)[:, None, None] * np.eye(12)
    floor = -rng.uniform(0.2, 1.0, size=200)
    w = np.linalg.eigvalsh(K).min(axis=1)
    below = w <= floor + FLOOR_TEST_MARGIN * np.abs(floor)
    assert 0 < below.sum() < 200
    got = ~tets.above_floor(K, floor, FLOOR_TEST_MARGIN)
    assert np.array_equal(got, below)
    assert np.array_equal(candidate_elements(K, floor), np.flatnonzero(below))


def test_reference_gradients_paths_agree(rng, numpy_then_restore):
    """The shape gradients from the rig's shape (``rest_shape: rig``), compiled against
    numpy: the same rows to round-off, the same elements flattened (kept at rest)."""
    mesh, x = _mesh_and_shape(rng)
    x_ref = x.copy().reshape(-1, 3)
    flat_tet = mesh.T[3]
    x_ref[flat_tet[1]] = x_ref[flat_tet[0]]  # one vertex onto another: flattened
    out = {}
    for path in ("numba", "numpy"):
        kernels.use_kernels(path)
        out[path] = reference_gradients(mesh, x_ref.ravel())
    (Gc, fc), (Gn, fn) = out["numba"], out["numpy"]
    assert fn is not None and fn[3] and np.array_equal(fc, fn)
    np.testing.assert_array_equal(Gc[fn], mesh.shape_gradients[fn])
    scale = np.abs(Gn).max(axis=(1, 2), keepdims=True)
    assert np.max(np.abs(Gc - Gn) / scale) < 1e-13
    assert not np.array_equal(Gn[~fn], mesh.shape_gradients[~fn])  # measured from x_ref
