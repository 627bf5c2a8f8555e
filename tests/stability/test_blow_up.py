"""The blow-up guard: a large, smooth, converged motion is kept; a real blow-up (an energy
unbounded below) is still caught.

Scenes: the reference implementation's sphere with its animation amplitude times 5; the
3 m bar made of a material whose energy falls without bound as it deforms.
"""

from dataclasses import dataclass

import numpy as np
import pytest

from pipeline.config.shot import MaterialConfig
from pipeline.reference.scene import read_reference_scene
from pipeline.physics.material import make_material
from secondary.materials.base import Material
from secondary.solver import SimulationError, Solver, SolverSettings
from secondary.tetmesh import TetMesh
from tests.conftest import require_asset
from pipeline.demo.bars import Bar, wave


def test_the_sphere_with_a_5x_animation_is_kept():
    """Pass: every frame of the sphere scene with 5 times its rig displacement converges
    in one substep, with no intervention, and its secondary motion reaches about the
    body's size (measured 1.03). Before, the frame where it passed 1.0 was rejected
    after 16 substeps and the shot failed (exit 3)."""
    scene = read_reference_scene(require_asset("complementary-dynamics-cpp", "sphere",
                                               "sphere.json"))
    m = make_material(MaterialConfig(model=scene.model, youngs_modulus=scene.youngs_modulus,
                                     poisson_ratio=scene.poisson_ratio), arap_modulus="lambda")
    s = Solver(TetMesh(scene.X, scene.T), m, scene.J,
               SolverSettings(time_step=scene.dt, momentum_leaking=True))
    s.reset(5.0 * scene.rig_displacement(0))
    res = [s.step(5.0 * scene.rig_displacement(f)) for f in range(scene.n_frames)]
    assert all(r.converged and r.substeps == 1 and not r.interventions for r in res)
    assert 0.9 < max(r.secondary_displacement for r in res) < 2.0
    assert all(r.constraint_residual < 1e-8 for r in res)


@dataclass(frozen=True, eq=False)
class Collapsing(Material):
    """``psi = -k/2 |F - I|^2``: an energy unbounded below (a body that blows itself
    apart); the step energy is convex only while ``h^2 k`` is small against the mass."""

    k: float

    def energy(self, F):
        return -0.5 * self.k * ((F - np.eye(3)) ** 2).sum(axis=(1, 2))

    def gradient(self, F):
        return -self.k * (F - np.eye(3))

    def hessian(self, F, project=True):
        H = -self.k * np.broadcast_to(np.eye(9), (len(F), 9, 9)).copy()
        return np.zeros_like(H) if project else H


def test_a_real_blow_up_is_still_caught():
    """Pass: a body whose energy falls without bound as it deforms (negative stiffness:
    its motion grows exponentially, whatever the time step) raises ``SimulationError``
    naming the blow-up once it passes the rig's size, after the retries with substeps;
    the same body 10 times less unstable, whose motion is still small after 8 frames,
    is simulated (finite, converged)."""
    bar = Bar()
    slow = Solver(bar.mesh, Collapsing(k=1e3), bar.J, SolverSettings(time_step=1 / 24))
    res = [slow.step(wave(bar, f)) for f in range(8)]
    assert all(r.converged and np.all(np.isfinite(r.u_c)) for r in res)
    assert 1e-3 < res[-1].secondary_displacement < 0.1
    wild = Solver(bar.mesh, Collapsing(k=1e4), bar.J, SolverSettings(time_step=1 / 24))
    with pytest.raises(SimulationError, match="blew up.*16 substeps"):
        for f in range(8):
            wild.step(wave(bar, f))
