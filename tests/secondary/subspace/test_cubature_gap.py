"""The cluster cubature's stiffness gap: the quadratic it measures is the second-order
difference between the clustered and the exact energy, it turns with the body, and the
corrected step energy keeps its derivatives and its two solves' common minimiser."""

import numpy as np
import pytest

from secondary import ARAP, ElasticEnergy, SolverSettings, StableNeoHookean
from secondary.subspace import ReducedSettings, ReducedSolver, SubspaceSpec, build_subspace
from secondary.subspace.cubature import ClusterCubature
from secondary.subspace.cubature_gap import CubatureGap, body_rotation
from tests.secondary.subspace.helpers import affine, bar, rotation, wave

#: the gap is second order: at displacements of 1e-3 of the size, its quadratic model is
#: this close (relative)
QUADRATIC_TOL = 1e-3
#: the rig term is first order in the rig's strain: at a strain of 2e-2, this close
RIG_TERM_TOL = 5e-2
FD_TOL = 1e-6


def _setup(material, clusters=5):
    mesh, J = bar(6, 2, 2)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=clusters), material)
    cub = ClusterCubature(mesh, sub.Y, sub.labels, material)
    return mesh, J, sub, cub, CubatureGap(mesh, sub.Y, cub, J, material)


def _gap_energy(mesh, cub, material):
    exact = ElasticEnergy(mesh, material)

    def value(x):
        F = np.einsum("tai,taj->tij", x[mesh.T], mesh.shape_gradients)
        quad = 0.5 * cub.c * np.sum(cub.omega * np.einsum("tij,tij->t", F, F))
        return quad + cub.remainder(cub.sigma(x) / cub.s[:, None, None]) \
            - exact.energy(x.ravel())
    return value


def _handles(angle, lift):
    return np.stack([affine(np.eye(3), [0, 0, 0]),
                     affine(rotation([1, 0, 0], angle), [0, lift, 0.3 * lift])])


@pytest.mark.parametrize("material", ["arap", "neohookean", "graded"])
def test_the_gap_is_the_second_order_difference_of_the_two_energies(rng, material):
    n_tets = bar(6, 2, 2)[0].n_tets
    material = {"arap": ARAP(k=4e4), "neohookean": StableNeoHookean(mu=2e4, lam=4e4),
                # a ratio lam / mu that varies: one Hr per cluster
                "graded": StableNeoHookean(mu=2e4, lam=np.linspace(2e4, 8e4, n_tets))}[material]
    mesh, J, sub, cub, gap = _setup(material)
    value = _gap_energy(mesh, cub, material)
    Z = rng.normal(size=(sub.Y.shape[1], 3))
    Z *= 1e-3 * mesh.diameter / np.abs(sub.Y @ Z).max()
    model = 0.5 * Z.ravel() @ gap.dK @ Z.ravel()
    true = value(mesh.X + sub.Y @ Z) - value(mesh.X)
    assert model == pytest.approx(true, rel=QUADRATIC_TOL)
    if isinstance(material, ARAP):  # Jensen: the clusters are stiffer
        assert np.linalg.eigvalsh(gap.dK)[0] >= -1e-9 * np.abs(gap.dK).max()


def test_the_rig_term_is_the_gap_gradient_and_turns_with_the_body():
    material = ARAP(k=4e4)
    mesh, J, sub, cub, gap = _setup(material)
    value = _gap_energy(mesh, cub, material)
    q = sub.Y.shape[1]
    R0 = rotation([0.3, 1.0, 0.2], 0.7)
    for turn in (np.eye(3), R0):
        A = _handles(0.02, 0.01)
        A = np.stack([np.hstack([turn @ a[:, :3], (turn @ a[:, 3])[:, None]]) for a in A])
        p = A.reshape(-1)
        xr = (J @ p).reshape(-1, 3)
        g = np.zeros((q, 3))
        eps = 1e-6 * mesh.diameter
        for k in range(q):
            for i in range(3):
                d = np.zeros((q, 3))
                d[k, i] = eps
                g[k, i] = (value(xr + sub.Y @ d) - value(xr - sub.Y @ d)) / (2 * eps)
        Q = body_rotation(cub.sigma(xr))
        model = gap.rig_term(p, Q).reshape(q, 3) @ Q.T
        assert np.linalg.norm(model - g) <= RIG_TERM_TOL * np.linalg.norm(g)
    rest = np.stack([affine(np.eye(3), [0, 0, 0])] * 2).reshape(-1)
    assert np.abs(gap.rig_term(rest, np.eye(3))).max() <= 1e-9 * np.abs(gap.T).max()


def _solver(method, gap_correction=True, clusters=8):
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=clusters), material)
    return ReducedSolver(mesh, material, J, settings, sub,
                         ReducedSettings(method=method, gap_correction=gap_correction,
                                         tolerance=1e-10)), wave(mesh, J)


def test_the_corrected_energy_keeps_its_gradient(rng):
    red, frames = _solver("newton")
    red.reset(rig_params=frames[0][1])
    for _, p in frames[1:4]:
        red.advance(rig_params=p)
    E = red.energy
    assert E.gap is not None
    z = E.begin_step(red.settings.time_step, red._rig(None, frames[4][1]))
    z = z + 1e-3 * rng.normal(size=z.shape)
    d = 1e-3 * rng.normal(size=z.shape)
    g = E.gradient(z)
    slope = float(np.sum(g * d))
    eps = 1e-4
    fd = (E.energy(z + eps * d) - E.energy(z - eps * d)) / (2 * eps)
    assert abs(fd - slope) <= FD_TOL * (abs(slope) + np.linalg.norm(g) * np.linalg.norm(d))
    assert E.difference(z, d, 0.5) == pytest.approx(E.energy(z + 0.5 * d) - E.energy(z),
                                                    rel=1e-6, abs=1e-9)


def test_local_global_and_newton_agree_with_the_correction():
    (lg, frames), (nt, _) = _solver("local_global"), _solver("newton")
    lg.reset(rig_params=frames[0][1])
    nt.reset(rig_params=frames[0][1])
    for _, p in frames[1:]:
        a, b = lg.advance(rig_params=p), nt.advance(rig_params=p)
    assert np.linalg.norm(a.z - b.z) <= 1e-6 * np.linalg.norm(b.z)
    plain, _ = _solver("local_global", gap_correction=False)
    plain.reset(rig_params=frames[0][1])
    for _, p in frames[1:]:
        c = plain.advance(rig_params=p)
    assert np.linalg.norm(a.z - c.z) > 1e-4 * np.linalg.norm(c.z)  # it does something


def test_one_cluster_per_tet_has_no_gap():
    red, _ = _solver("local_global", clusters=10_000)
    assert red.energy.gap is None


def test_the_full_check_indicates_and_corrects_and_resumes():
    from secondary.subspace.full_check import CheckedReducedSolver, FullCheck
    mesh, J = bar(4, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=8), material)

    def make():
        return CheckedReducedSolver(mesh, material, J, settings, sub,
                                    ReducedSettings(tolerance=1e-10),
                                    FullCheck(every=3, correct=True))
    frames = wave(mesh, J)
    checked = make()
    checked.reset(rig_params=frames[0][1])
    out, saved = [], None
    for i, (_, p) in enumerate(frames[1:]):
        if i == 7:
            saved = checked.get_state()
        out.append(checked.step(rig_params=p))
    flagged = [f for f in out if f.indicator is not None]
    assert len(flagged) == len(out) // 3
    assert all(0.0 <= f.indicator < 1.0 and f.corrected for f in flagged)
    assert all(np.all(np.isfinite(f.z)) for f in out)
    # resume from the checkpoint: the same frames, bit for bit
    again = make()
    again.reset(rig_params=frames[0][1])
    again.set_state(saved)
    for i, (_, p) in enumerate(frames[8:]):
        fr = again.step(rig_params=p)
        assert np.array_equal(fr.z, out[7 + i].z)
        assert fr.indicator == out[7 + i].indicator
