"""What renders: the world-space points of every mesh of a stage, per frame."""

from __future__ import annotations

import numpy as np
from pxr import UsdGeom

from .characters import read_characters
from .points import read_local_points
from .skel import skinned_prims
from .stage import check_frames, default_frames, local_to_world_per_frame, open_stage

__all__ = ["rendered_points"]


def rendered_points(path, frames=None) -> tuple[np.ndarray, dict]:
    """World-space points of every mesh as it renders: skinned by UsdSkel where bound,
    else its composed points.

    Parameters
    ----------
    path : str or os.PathLike
    frames : sequence of float, optional
        Default: the stage's integer time codes (or the points' time samples).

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
    chars, _ = read_characters(path, prims=list(skinned), frames=fr) if skinned else ([], [])
    out = {c.prim: c.primary_points for c in chars}
    xf_cache = UsdGeom.XformCache()
    for p in meshes:
        key = str(p.GetPath())
        if key in out:
            continue
        local = read_local_points(UsdGeom.Mesh(p).GetPointsAttr(), fr, path, key)
        M = local_to_world_per_frame(p, fr, xf_cache)
        out[key] = np.einsum("fni,fij->fnj", local, M[:, :3, :3]) + M[:, None, 3, :3]
    return fr, out
