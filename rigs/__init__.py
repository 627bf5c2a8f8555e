"""Rigs: the displacement ``u_r(p)`` of the rest vertices and its Jacobian ``J = du_r/dp``.

numpy and scipy only. Dof vectors are vertex-major interleaved (``x.reshape(n, 3)``);
affine handle parameters are the row-major entries of each 3x4 matrix ``[L | t]``.
"""

from rigs.blendshapes import BlendShapeRig
from rigs.generic import FiniteDifferenceRig, Rig
from rigs.handles import (
    PointHandles,
    affine_from_rt,
    axis_angle_matrix,
    euler_about_frame,
    euler_to_matrix,
    rotation_about_point,
)
from rigs.lbs import (
    LBSRig,
    affine_matrices,
    affine_params,
    identity_transforms,
    lbs_deform,
    lbs_jacobian,
)
from rigs.skeleton import (
    Skeleton,
    bone_forward_kinematics,
    directed_edge_parents,
    forward_kinematics,
    joint_depths,
)
from rigs.weights import (
    bounded_biharmonic_weights,
    harmonic_weights,
    lumped_mass,
    nearest_vertices,
    tet_gradients,
    tet_laplacian,
)

__all__ = [
    # lbs
    "lbs_jacobian",
    "affine_params",
    "affine_matrices",
    "identity_transforms",
    "lbs_deform",
    "LBSRig",
    # handles
    "axis_angle_matrix",
    "euler_to_matrix",
    "euler_about_frame",
    "affine_from_rt",
    "rotation_about_point",
    "PointHandles",
    # skeleton
    "joint_depths",
    "forward_kinematics",
    "Skeleton",
    "directed_edge_parents",
    "bone_forward_kinematics",
    # weights
    "tet_gradients",
    "tet_laplacian",
    "lumped_mass",
    "harmonic_weights",
    "bounded_biharmonic_weights",
    "nearest_vertices",
    # blend shapes and generic rigs
    "BlendShapeRig",
    "Rig",
    "FiniteDifferenceRig",
]
