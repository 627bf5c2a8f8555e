"""Per-element hyperelastic kernels: derivatives against finite differences, invariances,
PSD projections, the rotation-variant SVD and parameter handling."""

import numpy as np
import pytest

from secondary.materials import (
    ARAP,
    FixedCorotated,
    Linear,
    Material,
    StableNeoHookean,
    lame,
    project_psd,
    svd_rv,
)
from secondary.materials.svd import _svd_rv, _svd_rv_lapack

# Named tolerances
GRAD_RTOL = 1e-6  # analytic gradient vs central differences of the energy
HESS_RTOL = 1e-6  # exact Hessian vs central differences of the gradient
PROJ_RTOL = 1e-9  # analytic PSD projection vs eigh projection of the exact Hessian
PSD_TOL = 1e-8  # smallest eigenvalue of a projected Hessian >= -PSD_TOL * scale
SYM_RTOL = 1e-13  # Hessian symmetry
REST_ATOL = 1e-12  # energy and stress at rest, relative to the stiffness
SVD_RTOL = 1e-13  # SVD reconstruction and orthogonality
FD_STEP = 1e-6

N_ELEMENTS = 24

MATERIALS = {
    "linear": lambda: Linear(mu=1.3, lam=2.1),
    "arap": lambda: ARAP(k=1.7),
    "corotated": lambda: FixedCorotated(mu=1.1, lam=3.2),
    "neohookean": lambda: StableNeoHookean(mu=0.9, lam=4.5),
}
ROTATION_INVARIANT = ["arap", "corotated", "neohookean"]
SVD_BASED = ["arap", "corotated", "neohookean"]  # analytic eigensystem projection


def stiffness(material) -> float:
    """A scale for the material's stiffness, for absolute tolerances."""
    values = [np.max(np.abs(getattr(material, n))) for n in ("mu", "lam", "k") if hasattr(material, n)]
    return float(max(values))


# ----------------------------------------------------------------------------------------
# generated deformation gradients


def random_rotations(rng, n):
    Q, R = np.linalg.qr(rng.standard_normal((n, 3, 3)))
    Q = Q * np.sign(np.diagonal(R, axis1=1, axis2=2))[:, None, :]
    Q[np.linalg.det(Q) < 0, :, 0] *= -1.0
    return Q


def from_singular_values(rng, sigma):
    n = sigma.shape[0]
    return random_rotations(rng, n) @ (sigma[:, :, None] * random_rotations(rng, n).transpose(0, 2, 1))


def separated_singular_values(rng, n):
    """sigma_1 > sigma_2 > sigma_3 > 0 with gaps >= 0.2."""
    s3 = rng.uniform(0.4, 0.8, n)
    s2 = s3 + rng.uniform(0.2, 0.6, n)
    s1 = s2 + rng.uniform(0.2, 0.8, n)
    return np.stack([s1, s2, s3], axis=1)


def deformations(kind, n=N_ELEMENTS, seed=0):
    rng = np.random.default_rng(seed)
    if kind == "near_identity":
        return np.eye(3) + 1e-2 * rng.standard_normal((n, 3, 3))
    if kind == "large":
        return from_singular_values(rng, separated_singular_values(rng, n))
    if kind == "inverted":
        # det F < 0 with sigma_2 + sigma_3 >= 0.2: no degenerate twist eigenvalue
        sigma = separated_singular_values(rng, n)
        sigma[:, 2] = -rng.uniform(0.1, 0.5, n)
        sigma[:, 1] = np.maximum(sigma[:, 1], -sigma[:, 2] + 0.2)
        sigma[:, 0] = np.maximum(sigma[:, 0], sigma[:, 1] + 0.2)
        F = from_singular_values(rng, sigma)
        assert np.all(np.linalg.det(F) < 0)
        return F
    raise ValueError(kind)


KINDS = ["near_identity", "large", "inverted"]


def repeated_singular_values():
    """Elements with exactly repeated singular values (still differentiable for all)."""
    rng = np.random.default_rng(7)
    sigma = np.array(
        [
            [1.5, 1.5, 0.7],
            [1.2, 0.6, 0.6],
            [2.0, 2.0, 2.0],
            [1.0, 1.0, -0.5],
            [1.3, 0.8, -0.8 + 0.3],
        ]
    )
    return np.concatenate([np.diag(sigma[2])[None], from_singular_values(rng, sigma)])


# ----------------------------------------------------------------------------------------
# finite differences


def fd_gradient(material, F, h=FD_STEP):
    G = np.zeros_like(F)
    for i in range(3):
        for j in range(3):
            dF = np.zeros((3, 3))
            dF[i, j] = h
            G[:, i, j] = (material.energy(F + dF) - material.energy(F - dF)) / (2 * h)
    return G


def fd_hessian(material, F, h=FD_STEP):
    H = np.zeros((F.shape[0], 9, 9))
    for c in range(9):
        dF = np.zeros(9)
        dF[c] = h
        dF = dF.reshape(3, 3)  # row-major: component c is F[c // 3, c % 3]
        H[:, :, c] = ((material.gradient(F + dF) - material.gradient(F - dF)) / (2 * h)).reshape(-1, 9)
    return H


def rel_err(actual, expected, floor):
    """Largest per-element relative error (Frobenius norms), with a floor on the scale."""
    axes = tuple(range(1, actual.ndim))
    num = np.sqrt(((actual - expected) ** 2).sum(axis=axes))
    den = np.maximum(np.sqrt((expected**2).sum(axis=axes)), floor)
    return float((num / den).max())


# ----------------------------------------------------------------------------------------
# lame


def test_lame_values():
    mu, lam = lame(1.0e6, 0.25)
    assert mu == pytest.approx(4.0e5, rel=1e-14)
    assert lam == pytest.approx(4.0e5, rel=1e-14)
    mu, lam = lame(2.0e5, 0.0)
    assert (mu, lam) == (pytest.approx(1.0e5), 0.0)
    mu, lam = lame(np.array([1.0e6, 3.0e6]), np.array([0.25, -0.5]))
    np.testing.assert_allclose(mu, [4.0e5, 3.0e6], rtol=1e-14)
    np.testing.assert_allclose(lam, [4.0e5, 3.0e6 * -0.5 / (0.5 * 2.0)], rtol=1e-14)
    assert lam[1] < 0  # auxetic


@pytest.mark.parametrize(
    "E, nu, match",
    [
        (0.0, 0.3, "youngs_modulus"),
        (-1.0e5, 0.3, "youngs_modulus"),
        (np.nan, 0.3, "youngs_modulus"),
        (1.0e5, 0.5, "poisson_ratio"),
        (1.0e5, 0.7, "poisson_ratio"),
        (1.0e5, -1.0, "poisson_ratio"),
        (np.array([1.0e5, 1.0e5]), np.array([0.3, 0.5]), "poisson_ratio"),
    ],
)
def test_lame_rejects_invalid(E, nu, match):
    with pytest.raises(ValueError, match=match):
        lame(E, nu)


# ----------------------------------------------------------------------------------------
# rotation-variant SVD


def svd_cases():
    rng = np.random.default_rng(3)
    n = 200
    return {
        "random": rng.standard_normal((n, 3, 3)),
        "near_identity": np.eye(3) + 1e-3 * rng.standard_normal((n, 3, 3)),
        "inverted": deformations("inverted", n),
        "rotations": random_rotations(rng, n),
        "reflections": random_rotations(rng, n) * np.array([1.0, 1.0, -1.0]),
        "identity": np.broadcast_to(np.eye(3), (4, 3, 3)).copy(),
        "zero": np.zeros((3, 3, 3)),
        "repeated": repeated_singular_values(),
        "rank_one": np.einsum("ti,tj->tij", rng.standard_normal((n, 3)), rng.standard_normal((n, 3))),
        "needle": from_singular_values(rng, np.tile([1.0, 1e-9, -1e-10], (n, 1))),
        "huge": 1e150 * rng.standard_normal((n, 3, 3)),
        "tiny": 1e-150 * rng.standard_normal((n, 3, 3)),
    }


def check_svd_rv(F, U, S, Vt):
    eye = np.eye(3)
    scale = np.abs(F).max(axis=(1, 2))[:, None, None] + 1e-300
    recon = U @ (S[:, :, None] * Vt)
    assert np.all(np.abs(recon - F) <= SVD_RTOL * 10 * scale)
    np.testing.assert_allclose(U.transpose(0, 2, 1) @ U, np.broadcast_to(eye, U.shape), atol=SVD_RTOL * 10)
    np.testing.assert_allclose(Vt @ Vt.transpose(0, 2, 1), np.broadcast_to(eye, U.shape), atol=SVD_RTOL * 10)
    np.testing.assert_allclose(np.linalg.det(U), 1.0, atol=SVD_RTOL * 10)
    np.testing.assert_allclose(np.linalg.det(Vt), 1.0, atol=SVD_RTOL * 10)
    tol = SVD_RTOL * 10 * scale[:, 0]
    assert np.all(S[:, 0] >= S[:, 1] - tol[:, 0])
    assert np.all(S[:, 1] >= np.abs(S[:, 2]) - tol[:, 0])
    assert np.all(S[:, :2] >= 0)
    np.testing.assert_allclose(np.abs(S) / scale[:, 0], np.linalg.svd(F, compute_uv=False) / scale[:, 0], atol=SVD_RTOL * 10)


@pytest.mark.parametrize("case", list(svd_cases()))
def test_svd_rv_contract(case):
    F = svd_cases()[case]
    U, S, Vt = svd_rv(F)
    check_svd_rv(F, U, S, Vt)
    # the sign of det F is carried by sigma_3 (where det F is not zero to rounding)
    scale = np.abs(F).max(axis=(1, 2))
    scale[scale == 0] = 1.0
    det = np.linalg.det(F / scale[:, None, None])
    clear = np.abs(det) > 1e-8
    assert np.all(np.sign(S[clear, 2]) == np.sign(det[clear]))


def test_svd_rv_inverted_has_negative_smallest_value():
    F = deformations("inverted")
    _, S, _ = svd_rv(F)
    assert np.all(S[:, 2] < 0) and np.all(S[:, :2] > 0)
    np.testing.assert_allclose(S.prod(axis=1), np.linalg.det(F), rtol=1e-12)


def test_svd_rv_lapack_fallback_path(monkeypatch):
    """Elements the Jacobi iteration leaves unconverged go through np.linalg.svd."""
    from secondary.materials import svd as svd_module

    fallback_sizes = []

    def counting(F):
        fallback_sizes.append(F.shape[0])
        return _svd_rv_lapack(F)

    monkeypatch.setattr(svd_module, "_svd_rv_lapack", counting)
    F = svd_cases()["random"]
    U, S, Vt = _svd_rv(F, max_sweeps=0)  # Gram sweeps only: some elements fall back
    assert len(fallback_sizes) == 1 and 0 < fallback_sizes[0] < F.shape[0]
    check_svd_rv(F, U, S, Vt)
    check_svd_rv(F, *_svd_rv_lapack(F.copy()))


def test_svd_rv_rejects_bad_input():
    with pytest.raises(ValueError, match="shape"):
        svd_rv(np.eye(3))
    F = np.broadcast_to(np.eye(3), (3, 3, 3)).copy()
    F[1, 0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        svd_rv(F)


# ----------------------------------------------------------------------------------------
# project_psd


def test_project_psd():
    rng = np.random.default_rng(5)
    X = rng.standard_normal((50, 6, 6))
    H = X + X.transpose(0, 2, 1)
    P = project_psd(H)
    assert np.array_equal(P, P.transpose(0, 2, 1))
    assert np.linalg.eigvalsh(P).min() >= -PSD_TOL * np.abs(H).max()
    np.testing.assert_allclose(project_psd(P), P, atol=1e-12)  # idempotent
    spd = X @ X.transpose(0, 2, 1)
    np.testing.assert_allclose(project_psd(spd), spd, atol=1e-12)
    Q = random_rotations(rng, 1)[0]
    D = Q @ np.diag([-2.0, 0.5, 3.0]) @ Q.T
    np.testing.assert_allclose(project_psd(D[None])[0], Q @ np.diag([0.0, 0.5, 3.0]) @ Q.T, atol=1e-14)


# ----------------------------------------------------------------------------------------
# derivatives against finite differences


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", list(MATERIALS))
def test_gradient_matches_finite_differences(name, kind):
    material = MATERIALS[name]()
    F = deformations(kind)
    G = material.gradient(F)
    assert G.shape == F.shape
    err = rel_err(G, fd_gradient(material, F), floor=1e-3 * stiffness(material))
    assert err < GRAD_RTOL, f"{name} {kind}: relative gradient error {err:.2e}"


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", list(MATERIALS))
def test_hessian_matches_finite_differences(name, kind):
    material = MATERIALS[name]()
    F = deformations(kind)
    H = material.hessian(F, project=False)
    assert H.shape == (F.shape[0], 9, 9)
    err = rel_err(H, fd_hessian(material, F), floor=1e-3 * stiffness(material))
    assert err < HESS_RTOL, f"{name} {kind}: relative Hessian error {err:.2e}"


@pytest.mark.parametrize("name", SVD_BASED)
def test_hessian_at_repeated_singular_values(name):
    material = MATERIALS[name]()
    F = repeated_singular_values()
    H = material.hessian(F, project=False)
    err = rel_err(H, fd_hessian(material, F), floor=1e-3 * stiffness(material))
    assert err < HESS_RTOL, f"{name}: relative Hessian error {err:.2e}"
    Hp = material.hessian(F, project=True)
    err = rel_err(Hp, project_psd(H), floor=stiffness(material))
    assert err < PROJ_RTOL, f"{name}: projection differs from eigh by {err:.2e}"


def test_hessian_is_row_major_vec():
    """Perturbing F[0, 1] alone moves H[:, :, 1] (= 3 * 0 + 1), not H[:, :, 3]."""
    material = StableNeoHookean(mu=1.0, lam=5.0)
    F = deformations("large", 4)
    dF = np.zeros((3, 3))
    dF[0, 1] = FD_STEP
    column = ((material.gradient(F + dF) - material.gradient(F - dF)) / (2 * FD_STEP)).reshape(-1, 9)
    H = material.hessian(F, project=False)
    np.testing.assert_allclose(H[:, :, 1], column, rtol=1e-6, atol=1e-8)
    assert not np.allclose(H[:, :, 3], column, rtol=1e-3)


# ----------------------------------------------------------------------------------------
# projections


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", list(MATERIALS))
def test_projected_hessian_is_psd_and_matches_eigh(name, kind):
    material = MATERIALS[name]()
    F = deformations(kind)
    Hp = material.hessian(F, project=True)
    scale = stiffness(material)
    assert np.linalg.eigvalsh(Hp).min() >= -PSD_TOL * scale
    err = rel_err(Hp, project_psd(material.hessian(F, project=False)), floor=scale)
    assert err < PROJ_RTOL, f"{name} {kind}: projection differs from eigh by {err:.2e}"


@pytest.mark.parametrize("name", SVD_BASED)
def test_projection_needed_and_done(name):
    """Strong compression or inversion makes the exact Hessian indefinite."""
    material = MATERIALS[name]()
    F = deformations("inverted")
    H = material.hessian(F, project=False)
    assert np.linalg.eigvalsh(H).min() < -1e-3 * stiffness(material)
    assert np.linalg.eigvalsh(material.hessian(F)).min() >= -PSD_TOL * stiffness(material)


@pytest.mark.parametrize("name", ["arap", "corotated"])
def test_projected_hessian_finite_where_twist_is_singular(name):
    """sigma_2 + sigma_3 = 0: the exact Hessian is unbounded, the projection is not."""
    material = MATERIALS[name]()
    rng = np.random.default_rng(11)
    F = from_singular_values(rng, np.tile([1.2, 0.5, -0.5], (6, 1)))
    F = np.concatenate([F, np.diag([1.0, 0.4, -0.4])[None], np.zeros((1, 3, 3))])
    Hp = material.hessian(F, project=True)
    assert np.all(np.isfinite(Hp))
    assert np.linalg.eigvalsh(Hp).min() >= -PSD_TOL * stiffness(material)


def test_linear_projection_clamps_indefinite_parameters():
    material = Linear(mu=1.0, lam=-1.0)  # 2 mu + 3 lam < 0: not a valid solid, projected
    F = deformations("large", 3)
    assert np.linalg.eigvalsh(material.hessian(F, project=False)).min() < -0.5
    Hp = material.hessian(F, project=True)
    np.testing.assert_allclose(Hp, project_psd(material.hessian(F, project=False)), atol=1e-12)


# ----------------------------------------------------------------------------------------
# symmetry, rest state, invariance, linearisation


@pytest.mark.parametrize("project", [False, True])
@pytest.mark.parametrize("name", list(MATERIALS))
def test_hessian_symmetric(name, project):
    material = MATERIALS[name]()
    F = np.concatenate([deformations(k) for k in KINDS])
    H = material.hessian(F, project=project)
    np.testing.assert_allclose(H, H.transpose(0, 2, 1), rtol=0, atol=SYM_RTOL * np.abs(H).max())
    if project:  # projected Hessians are symmetrised: exactly symmetric, ready for assembly
        assert np.array_equal(H, H.transpose(0, 2, 1))


@pytest.mark.parametrize("name", list(MATERIALS))
def test_rest_state_identity(name):
    material = MATERIALS[name]()
    F = np.broadcast_to(np.eye(3), (5, 3, 3)).copy()
    atol = REST_ATOL * stiffness(material)
    np.testing.assert_allclose(material.energy(F), 0.0, atol=atol)
    np.testing.assert_allclose(material.gradient(F), 0.0, atol=atol)


@pytest.mark.parametrize("name", ROTATION_INVARIANT)
def test_rest_state_rotations(name):
    material = MATERIALS[name]()
    R = random_rotations(np.random.default_rng(2), 20)
    atol = REST_ATOL * stiffness(material)
    np.testing.assert_allclose(material.energy(R), 0.0, atol=atol)
    np.testing.assert_allclose(material.gradient(R), 0.0, atol=atol)


def test_linear_is_not_rotation_invariant():
    R = random_rotations(np.random.default_rng(2), 5)
    assert np.all(Linear(mu=1.0, lam=1.0).energy(R) > 1e-3)


@pytest.mark.parametrize("name", ROTATION_INVARIANT)
def test_energy_invariant_under_rotations(name):
    """psi(Q F) = psi(F) = psi(F Q) for rotations Q, inverted elements included."""
    material = MATERIALS[name]()
    rng = np.random.default_rng(4)
    F = np.concatenate([deformations(k) for k in KINDS])
    Q = random_rotations(rng, F.shape[0])
    psi = material.energy(F)
    np.testing.assert_allclose(material.energy(Q @ F), psi, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(material.energy(F @ Q), psi, rtol=1e-12, atol=1e-14)


def test_small_strain_limit_is_linear_elasticity():
    """At rest the Hessians agree with linear elasticity of the same Lame parameters."""
    mu, lam = lame(1.0e5, 0.3)
    F = np.eye(3)[None]
    expected = Linear(mu, lam).hessian(F, project=False)
    for material in (FixedCorotated(mu, lam), StableNeoHookean.from_lame(mu, lam)):
        np.testing.assert_allclose(material.hessian(F, project=False), expected, atol=1e-9 * mu)
    np.testing.assert_allclose(
        ARAP(2.0 * mu).hessian(F, project=False), Linear(mu, 0.0).hessian(F), atol=1e-9 * mu
    )


def test_arap_gradient_and_energy_use_rotation_with_det_plus_one():
    """On inverted elements R = U V^T has det +1 and psi = k/2 |F - R|^2, P = k (F - R)."""
    k = 2.5
    F = deformations("inverted")
    U, _, Vt = _svd_rv_lapack(F.copy())
    R = U @ Vt
    np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=1e-12)
    material = ARAP(k)
    np.testing.assert_allclose(material.energy(F), 0.5 * k * ((F - R) ** 2).sum(axis=(1, 2)), rtol=1e-12)
    np.testing.assert_allclose(material.gradient(F), k * (F - R), rtol=1e-12, atol=1e-12)


def test_neohookean_is_smooth_through_inversion():
    """SNH energy, stress and Hessian are polynomials in F: exact at det F = 0 too."""
    material = StableNeoHookean(mu=1.0, lam=10.0)
    rng = np.random.default_rng(9)
    F = from_singular_values(rng, np.tile([1.3, 0.9, 0.0], (6, 1)))  # flat elements
    err = rel_err(material.gradient(F), fd_gradient(material, F), floor=1e-3)
    assert err < GRAD_RTOL
    H = material.hessian(F, project=False)
    assert rel_err(H, fd_hessian(material, F), floor=1e-3) < HESS_RTOL
    assert rel_err(material.hessian(F), project_psd(H), floor=10.0) < PROJ_RTOL


# ----------------------------------------------------------------------------------------
# parameters


PER_ELEMENT = {
    "linear": lambda p: Linear(mu=p[0], lam=p[1]),
    "arap": lambda p: ARAP(k=p[0]),
    "corotated": lambda p: FixedCorotated(mu=p[0], lam=p[1]),
    "neohookean": lambda p: StableNeoHookean(mu=p[0], lam=p[1]),
}


@pytest.mark.parametrize("name", list(PER_ELEMENT))
def test_per_element_parameters_broadcast(name):
    rng = np.random.default_rng(6)
    F = np.concatenate([deformations(k, 4) for k in KINDS])
    t = F.shape[0]
    params = (10.0 ** rng.uniform(3, 6, t), 10.0 ** rng.uniform(3, 6, t))
    batched = PER_ELEMENT[name](params)
    assert isinstance(batched, Material)
    singles = [PER_ELEMENT[name]((params[0][e], params[1][e])) for e in range(t)]
    for method, kwargs in (("energy", {}), ("gradient", {}), ("hessian", {"project": True})):
        got = getattr(batched, method)(F, **kwargs)
        want = np.stack([getattr(m, method)(F[e : e + 1], **kwargs)[0] for e, m in enumerate(singles)])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9 * np.abs(want).max())
    # a scalar parameter broadcasts against a per-element one
    mixed = PER_ELEMENT[name]((params[0], 2.0e4))
    assert mixed.energy(F).shape == (t,)


@pytest.mark.parametrize("name", list(PER_ELEMENT))
def test_parameter_validation(name):
    make = PER_ELEMENT[name]
    F = deformations("large", 5)
    with pytest.raises(ValueError, match="4 per-element values but F has 5"):
        make((np.ones(4), np.ones(4))).energy(F)
    with pytest.raises(ValueError, match="shape"):
        make((np.ones((5, 1)), np.ones((5, 1))))
    with pytest.raises(ValueError, match=">= 0"):
        make((-1.0, 1.0))
    with pytest.raises(ValueError, match="finite"):
        make((np.array([1.0, np.inf]), 1.0))
    with pytest.raises(ValueError, match=r"\(t, 3, 3\)"):
        make((1.0, 1.0)).gradient(np.eye(3))


@pytest.mark.parametrize("name", list(MATERIALS))
def test_empty_batch_and_frozen(name):
    material = MATERIALS[name]()
    F = np.zeros((0, 3, 3))
    assert material.energy(F).shape == (0,)
    assert material.gradient(F).shape == (0, 3, 3)
    assert material.hessian(F).shape == (0, 9, 9)
    assert material.hessian(F, project=False).shape == (0, 9, 9)
    with pytest.raises(AttributeError):
        material.mu = 3.0  # frozen dataclass (ARAP has no mu, which raises the same)
