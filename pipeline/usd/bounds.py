"""The extent of a SkelRoot whose meshes an augmented layer overrides.

UsdSkel computes a SkelRoot's extent (the bound ``UsdGeom.BBoxCache`` and renderers use
for everything under it, without looking further down) from its skeletons' joints and
the meshes they skin. Once the layer switches skinning off on a mesh (``skel:skeleton``
bound to nothing), that mesh no longer counts, and the SkelRoot is bounded by its joints
alone: the demo's root box was 0.006 x 0.23 x 0.006 against a 0.32 x 0.39 x 0.39 mesh,
so the character is culled or framed wrongly. The layer therefore authors the SkelRoot's
``extent`` per frame: the overridden meshes' new points, and what else is under the root
as the input bounds it (UsdSkel's own extent of the root where a mesh it still skins is
under it, else the bounds of the other geometry).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from .skel import skinned_prims
from .stage import matrix

__all__ = ["skel_root_extents"]


def _skel_roots_of(prim: Usd.Prim) -> list:
    """Every SkelRoot at or above ``prim``."""
    out, p = [], prim
    while p and not p.IsPseudoRoot():
        if p.IsA(UsdSkel.Root):
            out.append(p)
        p = p.GetParent()
    return out


def skel_root_extents(stage: Usd.Stage, overrides: Mapping[str, np.ndarray],
                      frames: np.ndarray) -> dict:
    """The extent of every SkelRoot above an overridden mesh, per frame.

    Parameters
    ----------
    stage : Usd.Stage
        The input stage.
    overrides : mapping of str to (F, n, 3) float
        Mesh prim path -> its new points per frame, in the mesh's local space.
    frames : (F,) float
        Time codes.

    Returns
    -------
    dict of str to (F, 2, 3) float64
        SkelRoot path -> ``[min, max]`` per frame in the SkelRoot's local space (what its
        ``extent`` attribute holds).
    """
    roots: dict = {}
    for sp in overrides:
        for root in _skel_roots_of(stage.GetPrimAtPath(sp)):
            roots.setdefault(str(root.GetPath()), (root, []))[1].append(sp)
    if not roots:
        return {}
    bound = skinned_prims(stage)
    xf = UsdGeom.XformCache()
    purposes = [UsdGeom.Tokens.default_, UsdGeom.Tokens.render, UsdGeom.Tokens.proxy]
    out = {}
    for path, (root, meshes) in roots.items():
        under = [p for p in Usd.PrimRange(root) if p.IsA(UsdGeom.Gprim)
                 and str(p.GetPath()) not in overrides]
        skinned_left = any(str(p.GetPath()) in bound for p in under)
        ext = np.empty((len(frames), 2, 3))
        for i, t in enumerate(frames):
            tc = Usd.TimeCode(float(t))
            xf.SetTime(tc)
            lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
            for sp in meshes:
                M, _ = xf.ComputeRelativeTransform(stage.GetPrimAtPath(sp), root)
                M = matrix(M)
                P = np.asarray(overrides[sp][i], dtype=np.float64) @ M[:3, :3] + M[3, :3]
                if len(P):
                    lo, hi = np.minimum(lo, P.min(axis=0)), np.maximum(hi, P.max(axis=0))
            boxes = []
            if skinned_left:  # UsdSkel's own bound covers the meshes it still skins
                e = UsdGeom.Boundable.ComputeExtentFromPlugins(UsdGeom.Boundable(root), tc)
                if e is not None and len(e) == 2:
                    boxes.append(np.asarray(e, dtype=np.float64))
            else:
                cache = UsdGeom.BBoxCache(tc, purposes, useExtentsHint=False)
                for p in under:
                    r = cache.ComputeRelativeBound(p, root).ComputeAlignedRange()
                    if not r.IsEmpty():
                        boxes.append(np.array([r.GetMin(), r.GetMax()], dtype=np.float64))
            for b in boxes:
                lo, hi = np.minimum(lo, b[0]), np.maximum(hi, b[1])
            if not np.all(np.isfinite(lo)):
                lo = hi = np.zeros(3)
            ext[i] = lo, hi
        out[path] = ext
    return out
