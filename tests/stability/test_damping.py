"""Stiffness (Rayleigh beta) damping is rotation-aware: it damps deformation, not rigid
rotations of a turned body.

Scene: the 3 m bar and a mass-spring cloth square, turned by the rig.
"""

import numpy as np
import pytest

from secondary.body import make_body
from secondary.incremental_potential import IncrementalPotential
from secondary.solver import Solver, SolverSettings
from secondary.springs import MassSpring
from secondary.surface import SurfaceMesh
from tests.secondary.surface_meshes import grid
from pipeline.demo.bars import Bar, jerk_and_stop, material, rotation


def _cloth(n=4):
    """A 1 m x 1 m cloth square of n x n squares in z = 0."""
    return SurfaceMesh(*grid(n, n))


def _damping_of_a_rigid_rotation(mesh, mat_, turn):
    """``d.D d / (|d|^2 |D|)`` for ``d`` an infinitesimal rigid rotation of the body turned
    by ``turn`` (rad about z), with D the damping metric of the step."""
    body = make_body(mesh, mat_, 1000.0 if mesh.element_kind == "tet" else 0.3)
    pot = IncrementalPotential(body.elastic, mesh.X.ravel(), body.M, stiffness_damping=0.1,
                               element_mass=body.element_mass)
    R = rotation([0, 0, 1], turn)
    x = mesh.X @ R.T
    u_r = (x - mesh.X).ravel()
    pot.begin_step(1 / 24, u_r, u_r, np.zeros(mesh.n_dofs))
    W = np.cross(np.eye(3), [0.3, -0.5, 0.8])  # an angular velocity, as a matrix
    d = (x @ W.T).ravel()
    D = pot._D(d)
    scale = np.abs(pot._Kd.data).max() * 0.1
    return float(d @ D) / (float(d @ d) * scale)


@pytest.mark.parametrize("body", ["tets", "cloth"])
def test_stiffness_damping_does_not_damp_a_rigid_rotation_of_a_turned_body(body):
    """Pass: for the body at rest and turned by 0.7 and 2 rad, the damping of a rigid
    rotation is round-off (below 1e-12 of the metric's scale). The rest stiffness
    damped it at 1.9e-2 on a turned body (the issue's measurement)."""
    if body == "tets":
        mesh, m = Bar(cells=(4, 1, 1)).mesh, material("arap", 1e5, 0.4)
    else:
        mesh, m = _cloth(), MassSpring(200.0, 5.0)
    for turn in (0.0, 0.7, 2.0):
        assert abs(_damping_of_a_rigid_rotation(mesh, m, turn)) < 1e-12, turn


def test_stiffness_damping_still_damps_the_jiggle():
    """Pass: with ``damping.stiffness = 0.02`` s the bar's swing after the rig stops (its
    peak-to-peak over 0.6 to 2 s at 24 fps, BDF2 so that the integrator damps little) is
    below 60% of the undamped swing."""
    bar, m = Bar(), material("arap", 1e5, 0.4)
    swing = {}
    for beta in (0.0, 0.02):
        s = Solver(bar.mesh, m, bar.J, SolverSettings(time_step=1 / 24, integrator="bdf2",
                                                      stiffness_damping=beta))
        s.reset(jerk_and_stop(bar, 0.0))
        tail = [s.step(jerk_and_stop(bar, k / 24)).secondary_displacement
                for k in range(1, 48)][14:]
        swing[beta] = max(tail) - min(tail)
    assert swing[0.0] > 1e-3
    assert swing[0.02] < 0.6 * swing[0.0]
