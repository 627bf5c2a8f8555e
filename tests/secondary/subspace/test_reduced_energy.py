"""The reduced step energies: gradients against finite differences of the energy, and the
term-by-term energy difference that the Newton line search uses."""

import numpy as np
import pytest

from secondary import ARAP, SolverSettings, StableNeoHookean
from secondary.subspace import ReducedSettings, ReducedSolver, SubspaceSpec, build_subspace
from tests.secondary.subspace.helpers import bar, wave

#: relative accuracy of central differences of the energy, and of a difference computed
#: by subtracting two energies
FD_TOL = 1e-6
SUBTRACTION_TOL = 1e-8


def _energy(material, cubature, rest_shape, rng):
    """A reduced energy in the middle of a damped step with gravity, at a random ``z``."""
    mesh, J = bar(4, 2, 2)
    settings = SolverSettings(time_step=1 / 24, rest_shape=rest_shape, mass_damping=1.5,
                              stiffness_damping=0.01, gravity=(0.0, -9.81, 0.0))
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=8), material)
    red = ReducedSolver(mesh, material, J, settings, sub,
                        ReducedSettings(method="newton", cubature=cubature))
    frames = wave(mesh, J, bulge=0.3)
    red.reset(frames[0][0])
    for u_r, _ in frames[1:4]:
        red.advance(u_r)
    E = red.energy
    z0 = E.begin_step(settings.time_step, red._rig(frames[4][0], None))
    scale = 1e-2 * mesh.diameter * np.sqrt(mesh.volumes.sum() * 1000.0)
    z = z0 + scale * rng.normal(size=z0.shape)
    return E, z, scale * rng.normal(size=z0.shape)


@pytest.mark.parametrize("rest_shape", ["rest", "rig"])
@pytest.mark.parametrize("cubature", ["clusters", "all_tets"])
@pytest.mark.parametrize("material", [ARAP(k=4e4), StableNeoHookean(mu=2e4, lam=4e4)],
                         ids=["arap", "neohookean"])
def test_gradient_and_difference_against_the_energy(rng, material, cubature, rest_shape):
    E, z, d = _energy(material, cubature, rest_shape, rng)
    g = E.gradient(z)
    slope = float(np.sum(g * d))
    eps = 1e-4
    fd = (E.energy(z + eps * d) - E.energy(z - eps * d)) / (2 * eps)
    assert abs(fd - slope) <= FD_TOL * (abs(slope) + np.linalg.norm(g) * np.linalg.norm(d))
    for a in (1.0, 0.3):
        sub = E.energy(z + a * d) - E.energy(z)
        assert abs(E.difference(z, d, a) - sub) <= SUBTRACTION_TOL * max(abs(E.energy(z)), 1.0)
    # a step so short that subtracting energies leaves no digits: the difference is still
    # the slope to first order
    a = 1e-9
    assert E.difference(z, d, a) == pytest.approx(a * slope, rel=1e-5)
