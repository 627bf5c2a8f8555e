"""What renders: the world-space points of every mesh of a stage, per frame."""

from __future__ import annotations

import numpy as np
from pxr import UsdGeom

from .characters import read_characters
from .points import read_local_points
from .skel import skinned_prims
from .stage import (check_finite, check_frames, default_frames, local_to_world,
                    local_to_world_per_frame, open_stage)

__all__ = ["rendered_points", "world_points"]


def world_points(stage, prims, skinned, frames, path, rest_sizes: dict | None = None) -> dict:
    """World-space points of the meshes ``prims`` of an open ``stage`` at ``frames``, as
    they render: UsdSkel's skinning for those in ``skinned``, else their composed
    points (``path`` names the stage in errors). Shared by `rendered_points` and the
    preview's `pipeline.usd.meshes.read_mesh_points`.

    ``rest_sizes``, when given, receives the size ``secondary run`` measures each skinned
    mesh by (the bounding-box diagonal of its rest points in world space,
    :attr:`pipeline.usd.Character.extent_diagonal`, stage units).

    Returns
    -------
    dict of prim path -> (F, n, 3) float64, stage units
    """
    out = {}
    want = [sp for sp in prims if sp in set(skinned)]
    if want:
        chars, _ = read_characters(stage, prims=want, frames=frames)
        out.update({c.prim: c.primary_points for c in chars})
        if rest_sizes is not None:
            rest_sizes.update({c.prim: float(c.extent_diagonal) for c in chars})
    xf_cache = UsdGeom.XformCache()
    for sp in prims:
        if sp in out:
            continue
        prim = stage.GetPrimAtPath(sp)
        local = read_local_points(UsdGeom.Mesh(prim).GetPointsAttr(), frames, path, sp)
        world = local_to_world(local, local_to_world_per_frame(prim, frames, xf_cache))
        check_finite(world, frames, "points", path, sp)
        out[sp] = world
    return out


def rendered_points(path, frames=None, rest_sizes: dict | None = None
                    ) -> tuple[np.ndarray, dict]:
    """World-space points of every mesh as it renders: skinned by UsdSkel where bound,
    else its composed points.

    Parameters
    ----------
    path : str or os.PathLike
    frames : sequence of float, optional
        Default: the stage's integer time codes (or the points' time samples).
    rest_sizes : dict, optional
        Receives the rest size of each skinned mesh (see :func:`world_points`).

    Returns
    -------
    frames : (F,) float
    points : dict of prim path -> (F, n, 3) float
    """
    stage = open_stage(path)
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    mesh_paths = {str(p.GetPath()) for p in meshes}
    # a skeleton may also skin curves and rigid gprims: only its meshes render here
    skinned = [prim for prim in skinned_prims(stage) if prim in mesh_paths]
    if frames is None:
        times = set()
        for p in meshes:
            times.update(UsdGeom.Mesh(p).GetPointsAttr().GetTimeSamples())
        fr = default_frames(stage, times)
    else:
        fr = check_frames(frames, path)
    return fr, world_points(stage, sorted(mesh_paths), skinned, fr, path, rest_sizes)
