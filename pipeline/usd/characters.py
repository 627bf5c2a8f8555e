"""Reading the characters of a USD file: which meshes, which frames, and point caches.

`read_characters` picks the meshes (every mesh a skeleton deforms, or the prims named),
the frames (the stage's range by default), and reads each one: through UsdSkel
(:mod:`pipeline.usd.skel`) where a skeleton deforms it, else as a point cache (its
points as authored over time, brought to the world).
"""

from __future__ import annotations

import logging
from typing import Sequence

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from pipeline.errors import InputError

from .character import Character, extent_diagonal
from .points import read_local_points
from .skel import SkelBinding, read_skel_mesh, skinned_prims
from .stage import (apply_transform, check_finite, check_frames, default_frames,
                    local_to_world_per_frame, open_source)
from .topology import mesh_topology, orientation_flip, triangulate

__all__ = ["read_characters", "read_point_cache"]

log = logging.getLogger(__name__)


def read_characters(path, prims: Sequence[str] | None = None, frames=None):
    """Read the skinned and point-cached meshes of a USD file or an open stage.

    Parameters
    ----------
    path : str, os.PathLike or Usd.Stage
        A USD file (.usd, .usda, .usdc, .usdz), or an open stage (read, never modified;
        messages name it by :func:`pipeline.usd.stage.stage_name`).
    prims : sequence of str, optional
        Mesh prim paths to read.  None reads every mesh that a skeleton under some
        SkelRoot deforms.  A listed mesh that no skeleton deforms is read as a point
        cache (its points as authored over time).
    frames : sequence of float, optional
        Time codes to read.  None: every integer time code from the stage's start
        to its end; a stage without a range uses the union of the time samples of
        the characters' skeleton animations and points, or a single frame if there
        are none.

    Returns
    -------
    characters : list of Character
    notes : list of str
        One line per prim skipped or read with a caveat (e.g. ``"skipped
        /Root/Curves: BasisCurves is not a mesh"``).

    Raises
    ------
    InputError
        Missing or unreadable file; a listed prim that is missing or not a Mesh; a
        point count that changes over time; NaN or inf points; joint influences
        that do not match the point count or the skeleton; no characters at all.
    """
    stage, path = open_source(path)
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    notes: list[str] = []
    bound = skinned_prims(stage, notes if prims is None else None)

    selected: list[tuple[Usd.Prim, SkelBinding | None]] = []
    if prims is None:
        for p, b in bound.items():
            if not b.prim.IsA(UsdGeom.Mesh):
                notes.append(f"skipped {p}: {b.prim.GetTypeName() or 'untyped prim'} is not a mesh")
                continue
            selected.append((b.prim, b))
        if not selected:
            off = [str(q.GetPath()) for q in stage.Traverse() if q.IsA(UsdGeom.Mesh)
                   and _skinning_off(q)]
            raise InputError(
                "no skinned meshes found under any SkelRoot; name point-cached meshes in "
                "the config, one 'characters' entry each with its 'prim' path (and "
                "'rig: handles' with its 'handles')" + (
                    f"; the skinning of {', '.join(off[:3])}{' ...' if len(off) > 3 else ''} "
                    "is switched off (an empty skel:skeleton over its weights): the stage "
                    "already shows secondary's result for it; simulate the stage without "
                    "that layer" if off else ""),
                path=path,
            )
    else:
        if isinstance(prims, str):
            prims = [prims]
        for p in prims:
            sp = str(p)
            if not Sdf.Path.IsValidPathString(sp) or not Sdf.Path(sp).IsAbsolutePath():
                raise InputError("not a valid absolute prim path" + _meshes_it_has(stage, bound),
                                 path=path, key=sp)
            prim = stage.GetPrimAtPath(sp)
            if not prim or not prim.IsValid():
                raise InputError("no such prim in the stage" + _meshes_it_has(stage, bound),
                                 path=path, key=sp)
            if not prim.IsA(UsdGeom.Mesh):
                raise InputError(
                    f"is a {prim.GetTypeName() or 'untyped prim'}, not a Mesh"
                    + _meshes_it_has(stage, bound), path=path, key=sp
                )
            selected.append((prim, bound.get(sp)))

    # Frames.
    if frames is None:
        samples: list[float] = []
        if not stage.HasAuthoredTimeCodeRange():
            for prim, b in selected:
                samples += UsdGeom.Mesh(prim).GetPointsAttr().GetTimeSamples()
                if b is not None:
                    anim = b.skel.GetAnimQuery()
                    if anim:
                        samples += anim.GetJointTransformTimeSamples()
                        samples += anim.GetBlendShapeWeightTimeSamples()
        fr = default_frames(stage, samples)
    else:
        fr = check_frames(frames, path)

    chars = []
    xf_cache = UsdGeom.XformCache()
    for prim, b in selected:
        if b is None:
            ch = read_point_cache(stage, prim, fr, path, xf_cache, notes)
        else:
            ch = read_skel_mesh(stage, b, fr, path, xf_cache, notes)
        ch.meters_per_unit = mpu
        chars.append(ch)
    for note in notes:
        log.debug("%s: %s", path, note)
    return chars, notes


#: meshes named in a message at most
_LISTED = 8


def _meshes_it_has(stage, bound: dict) -> str:
    """``"; the stage's skinned meshes: /A, /B (other meshes: /C)"``, for a message about
    a prim path that is wrong."""
    def names(paths):
        paths = list(paths)
        more = f" and {len(paths) - _LISTED} more" if len(paths) > _LISTED else ""
        return ", ".join(paths[:_LISTED]) + more

    skinned = [p for p, b in bound.items() if b.prim.IsA(UsdGeom.Mesh)]
    others = [str(p.GetPath()) for p in stage.Traverse()
              if p.IsA(UsdGeom.Mesh) and str(p.GetPath()) not in bound]
    text = f"; the stage's skinned meshes: {names(skinned)}" if skinned else \
        "; the stage has no skinned mesh"
    if others:
        text += f" (meshes no skeleton deforms, point caches: {names(others)})"
    return text


def _skinning_off(prim) -> bool:
    """A mesh with skinning weights and an explicitly empty ``skel:skeleton``: skinning
    switched off, as an augmented layer does."""
    rel = prim.GetRelationship("skel:skeleton")
    return bool(rel and rel.HasAuthoredTargets() and not rel.GetTargets()
                and prim.HasAttribute("primvars:skel:jointWeights"))


def read_point_cache(stage, prim, frames, path, xf_cache, notes) -> Character:
    """The `Character` of a mesh no skeleton deforms: its composed points at `frames`
    (F,) brought to the world, the first frame as the rest pose."""
    sp = str(prim.GetPath())
    mesh = UsdGeom.Mesh(prim)
    attr = mesh.GetPointsAttr()
    if not attr.GetNumTimeSamples():
        notes.append(
            f"{sp}: no skeleton deforms it and its points are not time-sampled; "
            "read as a static point cache"
        )
    local = read_local_points(attr, frames, path, sp)
    M = local_to_world_per_frame(prim, frames, xf_cache)
    world = local  # transformed in place where the mesh is not at the world origin
    eye = np.eye(4)
    for i in range(frames.size):
        if not np.array_equal(M[i], eye):
            world[i] = apply_transform(local[i], M[i])
    check_finite(world, frames, "points", path, sp)
    n = world.shape[1]
    counts, idx = mesh_topology(mesh, n, path, float(frames[0]))
    faces = triangulate(counts, idx, orientation_flip(mesh, M[0]))
    rest = world[0].copy()
    off = _skinning_off(prim)
    if off:
        notes.append(f"{sp}: its skinning is switched off (an empty skel:skeleton over its "
                     "weights, as secondary's layers write): its points are an earlier "
                     "result's; to simulate it again, use the stage without that layer")
    return Character(
        prim=sp,
        kind="points",
        skinning_off=off,
        frames=frames.copy(),
        rest_points=rest,
        faces=faces,
        face_vertex_counts=counts,
        face_vertex_indices=idx,
        primary_points=world,
        mesh_to_world=M,
        weights=None,
        joint_names=(),
        skinning_method=None,
        extent_diagonal=extent_diagonal(rest),
    )
