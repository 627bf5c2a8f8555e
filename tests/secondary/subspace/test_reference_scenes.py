"""The reduced solve against the converged full solve on the reference scenes: the error
falls as modes are added, and the whole constrained space gives the full solve back."""

import numpy as np
import pytest

from pipeline.reference.scene import read_reference_scene
from secondary import ARAP, NewtonSettings, Solver, SolverSettings, TetMesh, lame
from secondary.subspace import (ReducedSettings, ReducedSolver, SubspaceSpec, build_subspace,
                                constraint_matrix)
from secondary.subspace.eigenmodes import free_dimension
from tests.conftest import require_asset


def _scene(name, frames):
    """Mesh, material, rig, settings (the reference implementation's conventions) and the
    converged full-space u_c of the first ``frames`` frames."""
    scene = read_reference_scene(require_asset("complementary-dynamics-cpp", name,
                                               f"{name}.json"))
    mesh = TetMesh(scene.X, scene.T)
    material = ARAP(k=lame(scene.youngs_modulus, scene.poisson_ratio)[1])
    settings = SolverSettings(time_step=scene.dt, momentum_leaking=True,
                              newton=NewtonSettings(tolerance=1e-9, reuse_factorization=False))
    full = Solver(mesh, material, scene.J, settings)
    full.reset(scene.rig_displacement(0))
    ref = np.array([full.step(scene.rig_displacement(i)).u_c for i in range(frames)])
    return scene, mesh, material, settings, ref


def _error(scene, mesh, material, settings, ref, spec, tolerance=1e-8):
    sub = build_subspace(mesh, scene.J, settings, spec, material)
    solver = ReducedSolver(mesh, material, scene.J, settings, sub,
                           ReducedSettings(tolerance=tolerance, max_iterations=5000))
    solver.reset(rig_params=scene.rig_params(0))
    out = np.array([sub.displacement(solver.advance(rig_params=scene.rig_params(i)).z)
                    for i in range(len(ref))])
    return float(np.sqrt(np.sum((out - ref) ** 2) / np.sum(ref ** 2)))


def test_sphere_error_falls_with_modes_to_the_full_solve():
    scene, mesh, material, settings, ref = _scene("sphere", 30)
    errors = [_error(scene, mesh, material, settings, ref,
                     SubspaceSpec(modes=m, clusters=mesh.n_tets)) for m in (2, 4, 8)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[0] > 0.2
    # every mode the constraint leaves: the full solve (the sphere's leaking constraint
    # leaves 3n - rank C dofs, which the per-column constraint spans)
    C, _, _ = constraint_matrix(mesh, scene.J, settings)
    spec = SubspaceSpec(modes=free_dimension(mesh, C, "vertex"), clusters=mesh.n_tets)
    assert _error(scene, mesh, material, settings, ref, spec, tolerance=1e-11) < 1e-6


@pytest.mark.slow
def test_elephant_error_falls_with_modes_and_clusters():
    scene, mesh, material, settings, ref = _scene("elephant", 40)
    by_modes = [_error(scene, mesh, material, settings, ref, SubspaceSpec(modes=m, clusters=100),
                       tolerance=1e-6) for m in (4, 16, 32)]
    assert by_modes[0] > by_modes[1] > by_modes[2]
    exact = _error(scene, mesh, material, settings, ref,
                   SubspaceSpec(modes=16, clusters=mesh.n_tets), tolerance=1e-6)
    assert exact < by_modes[1]
