"""Small USD stages for the tests of pipeline.usd, built with pxr directly (independently
of the package under test), and helpers to inspect what UsdSkel makes of a stage."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

#: Relative tolerance on positions, against the character's size (float32 data).
POS_RTOL = 2e-6

QUAD_COUNTS = [4, 4]
QUAD_INDICES = [0, 1, 4, 3, 1, 2, 5, 4]
GRID = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], float)


def translate(x, y, z):
    """A row-vector 4x4 translation."""
    M = np.eye(4)
    M[3, :3] = (x, y, z)
    return M


def rot_z(a):
    """A row-vector 4x4 rotation by ``a`` radians about z."""
    M = np.eye(4)
    c, s = np.cos(a), np.sin(a)
    M[:2, :2] = [[c, s], [-s, c]]  # row-vector convention
    return M


def by_prim(chars):
    return {c.prim: c for c in chars}


def bake_skinning(path: Path):
    """UsdSkel.BakeSkinning of `path` into an in-memory layer over it."""
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.subLayerPaths.append(str(path))
    stage = Usd.Stage.Open(layer)
    assert UsdSkel.BakeSkinning(stage.Traverse())
    return stage


def baked_frames(baked, prim: str) -> list:
    """The time codes at which BakeSkinning wrote `prim`'s points (the skeleton's keys):
    the only ones where the baked points are UsdSkel's skinning, not an interpolation."""
    return list(baked.GetPrimAtPath(prim).GetAttribute("points").GetTimeSamples())


def baked_world_points(baked, prim: str, frames) -> np.ndarray:
    """(F, n, 3) world-space points of `prim` on a `bake_skinning` stage at `frames`
    (each one of `baked_frames`), through pxr's own local-to-world transform."""
    p = baked.GetPrimAtPath(prim)
    attr, xf = p.GetAttribute("points"), UsdGeom.Xformable(p)
    samples = set(attr.GetTimeSamples())
    out = []
    for t in frames:
        assert t in samples, f"{prim}: BakeSkinning wrote no sample at {t}"
        P = np.asarray(attr.Get(t), float)
        M = np.array(xf.ComputeLocalToWorldTransform(t))  # row vectors: p M
        out.append(P @ M[:3, :3] + M[3, :3])
    return np.stack(out)


def skinned_targets(stage):
    cache = UsdSkel.Cache()
    out = set()
    for prim in stage.Traverse():
        if prim.IsA(UsdSkel.Root):
            root = UsdSkel.Root(prim)
            cache.Populate(root, Usd.PrimDefaultPredicate)
            for b in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
                out |= {str(q.GetPrim().GetPath()) for q in b.GetSkinningTargets()}
    return out


def make_point_cache(path: Path, frames=(1, 2, 3), counts=None, nan_at=None, time_range=True,
                     translate=(0.0, 0.0, 0.0)):
    stage = Usd.Stage.CreateNew(str(path))
    if time_range:
        stage.SetStartTimeCode(frames[0])
        stage.SetEndTimeCode(frames[-1])
    xf = UsdGeom.Xform.Define(stage, "/World")
    xf.AddTranslateOp().Set(Gf.Vec3d(*translate))
    mesh = UsdGeom.Mesh.Define(stage, "/World/Cloth")
    mesh.GetFaceVertexCountsAttr().Set(QUAD_COUNTS)
    mesh.GetFaceVertexIndicesAttr().Set(QUAD_INDICES)
    UsdGeom.BasisCurves.Define(stage, "/World/Hair").GetPointsAttr().Set([(0, 0, 0), (0, 1, 0)])
    for i, t in enumerate(frames):
        n = GRID.shape[0] if counts is None else counts[i]
        P = np.resize(GRID, (n, 3)) + [0, 0, 0.1 * i]
        if nan_at is not None and nan_at == t:
            P[2, 1] = np.nan
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(P.astype(np.float32)), float(t))
    stage.GetRootLayer().Save()
    return path

