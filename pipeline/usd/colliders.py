"""The meshes a character collides with (``contact.colliders``), as they render per frame.

A collider is any mesh prim of the stage: static, animated by its points or transforms,
or skinned by UsdSkel (its skinned points), moving kinematically: the solve never moves
it. Missing prims, prims that are not meshes and NaN points are refused (exit 2, naming
the prim).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import UsdGeom

from pipeline.errors import InputError

from .rendered import world_points
from .skel import skinned_prims
from .stage import local_to_world_per_frame
from .topology import mesh_topology, orientation_flip, triangulate

__all__ = ["Colliders", "read_colliders"]


@dataclass(frozen=True)
class Colliders:
    """Every collider of a character, concatenated.

    Attributes
    ----------
    prims : tuple of str
    faces : (f, 3) int64
        Triangles into the concatenated points.
    points : (F, n, 3) float
        World-space points per frame (stage units).
    """

    prims: tuple
    faces: np.ndarray
    points: np.ndarray


def _mesh(stage, sp: str, config_path, key: str):
    prim = stage.GetPrimAtPath(sp) if sp.startswith("/") else None
    if prim is None or not prim.IsValid():
        raise InputError(f"collider {sp}: no such prim in the stage", config_path, key)
    if not prim.IsA(UsdGeom.Mesh):
        raise InputError(f"collider {sp}: not a mesh (a {prim.GetTypeName() or 'typeless'} "
                         "prim): name a Mesh prim", config_path, key)
    return prim


def read_colliders(stage, prims, frames, path, config_path=None,
                   key: str = "contact.colliders") -> Colliders:
    """The colliders ``prims`` of an open ``stage`` at ``frames`` (``path`` names the
    stage in errors, ``config_path`` and ``key`` the config)."""
    frames = np.asarray(frames, dtype=float)
    meshes = [_mesh(stage, sp, config_path, key) for sp in prims]
    bound = skinned_prims(stage)
    skinned = [sp for sp in prims if sp in bound]
    try:
        pts = world_points(stage, list(prims), skinned, frames, path)
    except InputError as err:
        raise InputError(f"collider: {err.message}", config_path,
                         f"{key}: {err.key}" if err.key else key) from None
    faces, points, offset = [], [], 0
    xf = UsdGeom.XformCache()
    for sp, prim in zip(prims, meshes):
        P = pts[sp]
        n = P.shape[1]
        mesh = UsdGeom.Mesh(prim)
        counts, idx = mesh_topology(mesh, n, path, float(frames[0]))
        M = local_to_world_per_frame(prim, frames[:1], xf)[0]
        faces.append(triangulate(counts, idx, orientation_flip(mesh, M)) + offset)
        points.append(P)
        offset += n
    return Colliders(prims=tuple(prims),
                     faces=np.vstack(faces) if faces else np.zeros((0, 3), np.int64),
                     points=np.concatenate(points, axis=1) if points
                     else np.zeros((len(frames), 0, 3)))
