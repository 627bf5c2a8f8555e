"""Reduced subspaces of the secondary motion (Fast Complementary Dynamics).

Build a subspace once per character, then simulate with :class:`ReducedSolver`, which
has the interface of :class:`secondary.Solver`::

    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=16, clusters=100), material)
    solver = ReducedSolver(mesh, material, J, settings, sub, ReducedSettings())
    render = RenderMap(sub, E)            # render-vertex displacements from z
    solver.reset(rig_params=p0)
    for p in rig_parameters:
        frame = solver.advance(rig_params=p)
        du = render(frame.z)              # (r, 3) float32

A built subspace is saved with :func:`save_subspace` (``.npz``, with the caller's key) and
read back with :func:`load_subspace`, which raises :class:`SubspaceCacheError` for any
file it cannot trust.
"""

from .basis import (CONSTRAINT_TOLERANCE, SUBSPACE_TYPES, Subspace, SubspaceError,
                    SubspaceSpec, build_subspace, constraint_matrix)
from .clusters import cluster_tets
from .eigenmodes import skinning_eigenmodes, weight_conditions
from .reduced_solver import ReducedFrame, ReducedSettings, ReducedSolver, ReducedStepResult
from .render_map import RenderMap
from .storage import SubspaceCacheError, load_subspace, save_subspace

__all__ = [
    "Subspace", "SubspaceSpec", "SubspaceError", "build_subspace", "constraint_matrix",
    "CONSTRAINT_TOLERANCE", "SUBSPACE_TYPES",
    "skinning_eigenmodes", "weight_conditions", "cluster_tets",
    "ReducedSolver", "ReducedSettings", "ReducedFrame", "ReducedStepResult",
    "RenderMap", "save_subspace", "load_subspace", "SubspaceCacheError",
]
