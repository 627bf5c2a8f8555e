"""What a preview draws: per frame, the world-space points and the triangles of every
mesh of a cache, as it renders.

A cache is opened as a stage, so an augmented layer composes over its input (its points
win, and its empty ``skel:skeleton`` switches skinning off), and meshes that a skeleton
still deforms are skinned by UsdSkel itself (`read_characters`, which calls
``UsdSkel.SkinningQuery.ComputeSkinnedPoints``), the other meshes read as their composed
points brought to the world. Meshes that do not render are left out: invisible ones
(``visibility`` at the first frame) and ``guide`` / ``proxy`` purposes.

`open_mesh_cache` reads what does not change over the shot (which meshes, their
triangles, the frames, the stage's up axis, units and frame rate, and the input an
augmented layer records); `read_mesh_points` reads the points of any frames, so that a
long shot can be drawn a chunk of frames at a time.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

from pipeline.errors import InputError

from .characters import read_characters
from .rendered import world_points
from .skel import skinned_prims
from .stage import (check_frames, default_frames, local_to_world_per_frame,
                    open_stage)
from .topology import mesh_topology, orientation_flip, triangulate

__all__ = ["MeshCache", "INPUT_KEY", "open_mesh_cache", "read_mesh_points"]

log = logging.getLogger(__name__)

#: The customLayerData key of an augmented layer that names the cache it was made from.
INPUT_KEY = "secondary:input"

_HIDDEN_PURPOSES = ("guide", "proxy")


@dataclass(frozen=True)
class MeshCache:
    """The parts of a cache that stay fixed over the shot.

    Attributes
    ----------
    path : str
        The file.
    frames : (F,) float
        Its time codes: every integer time code of the stage's range, else the points'
        time samples, else one.
    prims : tuple of str, (k,)
        The mesh prims that render, in traversal order.
    faces : tuple of (f_i, 3) int64
        Triangles of each mesh (fan-triangulated polygons), wound counter-clockwise seen
        from outside in world space.
    n_points : tuple of int
        Points of each mesh.
    skinned : tuple of bool
        Whether UsdSkel deforms each mesh.
    up_axis : str
        ``"Y"`` or ``"Z"``.
    meters_per_unit : float
    frames_per_second : float
    input_path : str or None
        For an augmented layer, the cache it was made from (its customLayerData
        ``secondary:input``, relative paths taken from the layer's folder); else None.
    notes : tuple of str
        Meshes left out and why.
    """

    path: str
    frames: np.ndarray
    prims: tuple
    faces: tuple
    n_points: tuple
    skinned: tuple
    up_axis: str
    meters_per_unit: float
    frames_per_second: float
    input_path: str | None = None
    notes: tuple = field(default=())


def _renders(prim: Usd.Prim, t0: float, notes: list) -> bool:
    img = UsdGeom.Imageable(prim)
    if img.ComputeVisibility(Usd.TimeCode(t0)) == UsdGeom.Tokens.invisible:
        notes.append(f"skipped {prim.GetPath()}: invisible")
        return False
    purpose = str(img.ComputePurpose())
    if purpose in _HIDDEN_PURPOSES:
        notes.append(f"skipped {prim.GetPath()}: purpose {purpose!r} does not render")
        return False
    return True


def _recorded_input(stage: Usd.Stage, path: Path) -> str | None:
    value = stage.GetRootLayer().customLayerData.get(INPUT_KEY)
    if not value:
        return None
    p = Path(str(value))
    return str(p if p.is_absolute() else (path.parent / p))


def open_mesh_cache(path, frames=None) -> MeshCache:
    """Open a cache for previewing: its meshes, triangles, frames and stage metadata.

    Parameters
    ----------
    path : str or os.PathLike
        A USD file: a plain cache, a UsdSkel character, or an augmented layer.
    frames : sequence of float, optional
        The time codes to preview; default the stage's (see `MeshCache.frames`).

    Returns
    -------
    MeshCache

    Raises
    ------
    InputError
        Missing or unreadable file, no mesh that renders, bad topology.
    """
    p = Path(path)
    stage = open_stage(p)
    notes: list[str] = []
    meshes = [m for m in stage.Traverse() if m.IsA(UsdGeom.Mesh)]
    if frames is None:
        times: set = set()
        for m in meshes:
            times.update(UsdGeom.Mesh(m).GetPointsAttr().GetTimeSamples())
        fr = default_frames(stage, times)
    else:
        fr = check_frames(frames, p)
    t0 = float(fr[0])
    meshes = [m for m in meshes if _renders(m, t0, notes)]
    if not meshes:
        raise InputError("no mesh renders in this stage (nothing to preview)", path=p)
    bound = skinned_prims(stage)
    skinned = [str(m.GetPath()) for m in meshes if str(m.GetPath()) in bound]
    skel_faces = {}
    if skinned:
        chars, _ = read_characters(p, prims=skinned, frames=fr[:1])
        skel_faces = {c.prim: (c.faces, c.n_points) for c in chars}
    xf_cache = UsdGeom.XformCache()
    prims, faces, counts, is_skinned = [], [], [], []
    for m in meshes:
        sp = str(m.GetPath())
        if sp in skel_faces:
            tri, n = skel_faces[sp]
        else:
            mesh = UsdGeom.Mesh(m)
            pts = mesh.GetPointsAttr().Get(t0)
            n = 0 if pts is None else len(pts)
            if n == 0:
                notes.append(f"skipped {sp}: no points")
                continue
            c, idx = mesh_topology(mesh, n, p, t0)
            M = local_to_world_per_frame(m, fr[:1], xf_cache)[0]
            tri = triangulate(c, idx, orientation_flip(mesh, M))
        prims.append(sp)
        faces.append(np.ascontiguousarray(tri, dtype=np.int64))
        counts.append(int(n))
        is_skinned.append(sp in skel_faces)
    if not prims:
        raise InputError("no mesh with points renders in this stage", path=p)
    for note in notes:
        log.debug("%s: %s", p, note)
    return MeshCache(
        path=str(p), frames=fr, prims=tuple(prims), faces=tuple(faces),
        n_points=tuple(counts), skinned=tuple(is_skinned),
        up_axis=str(UsdGeom.GetStageUpAxis(stage)),
        meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
        frames_per_second=float(stage.GetFramesPerSecond()),
        input_path=_recorded_input(stage, p), notes=tuple(notes))


def read_mesh_points(cache: MeshCache, frames=None, prims=None) -> dict:
    """World-space points of the cache's meshes at some frames, as they render.

    Parameters
    ----------
    cache : MeshCache
    frames : sequence of float, optional
        Default ``cache.frames``.
    prims : sequence of str, optional
        A subset of ``cache.prims`` (default all).

    Returns
    -------
    dict of prim path -> (F, n, 3) float64
        Stage units, world space.

    Raises
    ------
    InputError
        A prim not in the cache, a point count that changed since `open_mesh_cache`,
        NaN or inf points.
    """
    fr = cache.frames if frames is None else check_frames(frames, cache.path)
    want = list(cache.prims if prims is None else prims)
    index = {sp: i for i, sp in enumerate(cache.prims)}
    for sp in want:
        if sp not in index:
            raise InputError("not a mesh this cache renders", path=cache.path, key=sp)
    skinned = [sp for sp in want if cache.skinned[index[sp]]]
    out = world_points(open_stage(cache.path), want, skinned, fr, cache.path)
    for sp in want:
        n = out[sp].shape[1]
        if n != cache.n_points[index[sp]]:
            raise InputError(
                f"point count changed: {n} points, {cache.n_points[index[sp]]} when opened",
                path=cache.path, key=sp)
    return {sp: out[sp] for sp in want}
