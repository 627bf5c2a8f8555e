"""Complementary dynamics on tet meshes and surfaces: the solver of ``secondary``.

Uses numpy and scipy only. The main entry point is :class:`Solver`::

    solver = Solver(TetMesh(X, T), ARAP(k=2 * mu), J, SolverSettings(time_step=1 / 24))
    for u_r in rig_displacements:
        u_c = solver.step(u_r).u_c
"""

from .constraint import KKTSolver, OrthonormalConstraint
from .elastic import ElasticEnergy
from .incremental_potential import IncrementalPotential
from .integrators import INTEGRATORS
from .interventions import INTERVENTIONS
from .leaking import leaking_weights
from .linsolve import available_backends, make_spd_solver
from .mass import consistent_mass, lumped_mass, surface_lumped_mass, vertex_masses
from .materials import ARAP, FixedCorotated, Linear, Material, StableNeoHookean, lame
from .mesh import boundary_faces, signed_volumes
from .newton import NewtonResult, NewtonSettings, newton
from .solver import SimulationError, Solver, SolverSettings, StepResult
from .springs import MassSpring, SpringEnergy
from .stepping import FrameSolver
from .surface import SurfaceMesh
from .tetmesh import TetMesh

__all__ = [
    "Solver", "SolverSettings", "StepResult", "SimulationError", "FrameSolver", "INTEGRATORS", "INTERVENTIONS",
    "TetMesh", "SurfaceMesh", "signed_volumes", "boundary_faces",
    "Material", "Linear", "ARAP", "FixedCorotated", "StableNeoHookean", "MassSpring", "lame",
    "ElasticEnergy", "SpringEnergy", "IncrementalPotential",
    "lumped_mass", "consistent_mass", "vertex_masses", "surface_lumped_mass",
    "OrthonormalConstraint", "KKTSolver", "leaking_weights",
    "NewtonSettings", "NewtonResult", "newton",
    "make_spd_solver", "available_backends",
]
