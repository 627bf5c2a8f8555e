"""USD reading and writing: the one package of the project that imports pxr.

Everything that leaves it is numpy arrays, plain Python values and its dataclasses;
pxr's CamelCase stays in here.  The conventions (row-vector matrices, stage units,
time codes) are in :mod:`pipeline.usd.stage`.

========================  =============================================================
module                    what it does
========================  =============================================================
``stage``                 open a stage with clear errors, `StageInfo`, frames, transforms
``topology``              a mesh's validated faces and their triangulation
``points``                composed points of a prim per frame (`read_points`)
``character``             `Character`: what reading a mesh gives
``skel``                  UsdSkel: which meshes a skeleton deforms, weights, skinning
``characters``            `read_characters`: choosing meshes and frames, point caches
``rendered``              `rendered_points`: what every mesh renders, per frame
``coverage``              `covered_frames`: the frames a cache covers; its sublayers
``tetprim``               `read_tet_mesh_prim`: a UsdGeom.TetMesh's vertices and tets
``output``                output paths, customLayerData, atomic export
``dependencies``          `stage_files`: every file opening a stage reads
``layer``                 `augmented_layer`, `write_augmented_layer`: the over layer, and
                          how it switches skinning off
``apply``                 `apply_in_session`, `stage_over`, `apply_to_edit_target`: an
                          augmented layer over a stage
``meshcache``             `write_mesh_cache`: a standalone time-sampled mesh
``author``                `SkelAsset` and `write_skel_asset`, for the demo and tests
========================  =============================================================
"""

try:  # one clear message (exit code 2 on the command line) instead of a traceback
    from pxr import Sdf as _Sdf, Usd as _Usd  # noqa: F401
except ImportError as _exc:
    from pipeline.errors import USD_INSTALL_HINT, MissingUsd

    raise MissingUsd(f"USD's Python bindings (pxr) cannot be imported ({_exc}): "
                     f"{USD_INSTALL_HINT}", name="pxr") from None

from .apply import apply_in_session, apply_to_edit_target, stage_over  # noqa: E402
from .author import JointAnimation, SkelAsset, skel_asset_stage, write_skel_asset
from .character import Character
from .colliders import Colliders, read_colliders
from .characters import read_characters
from .layer import STALE_ATTRIBUTES, augmented_layer, write_augmented_layer, write_over_input
from .meshcache import valid_prim_name, write_mesh_cache
from .dependencies import stage_files
from .output import check_output_path, reload_layer
from .points import read_points
from .primvars import read_point_primvars
from .rendered import rendered_points
from .coverage import covered_frames, sublayer_files
from .skel import WEIGHT_SUM_TOL
from .stage import StageInfo, is_stage, open_stage, stage_info, stage_name, world_to_local
from .tetprim import read_tet_mesh_prim

__all__ = [
    "STALE_ATTRIBUTES",
    "WEIGHT_SUM_TOL",
    "Character",
    "Colliders",
    "read_colliders",
    "JointAnimation",
    "SkelAsset",
    "StageInfo",
    "apply_in_session",
    "apply_to_edit_target",
    "augmented_layer",
    "check_output_path",
    "covered_frames",
    "is_stage",
    "open_stage",
    "read_characters",
    "read_points",
    "read_point_primvars",
    "read_tet_mesh_prim",
    "reload_layer",
    "rendered_points",
    "skel_asset_stage",
    "stage_name",
    "stage_over",
    "stage_files",
    "stage_info",
    "sublayer_files",
    "valid_prim_name",
    "world_to_local",
    "write_augmented_layer",
    "write_over_input",
    "write_mesh_cache",
    "write_skel_asset",
]
