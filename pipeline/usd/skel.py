"""UsdSkel characters: which meshes a skeleton deforms, their dense joint weights, and
their primary motion as UsdSkel skins it.

What UsdSkel does, and what is reproduced here
----------------------------------------------
UsdSkel skins a mesh in *skeleton* space: blend shapes are applied to the mesh's
local points, then the geomBindTransform and the joints' skinning transforms;
the result is brought to the world by the skeleton prim's local-to-world, and
the mesh prim's own transform is ignored.  A mesh with blend shapes and no joint
influences stays in its own local space.  `read_characters` returns UsdSkel's
own skinned points (``UsdSkel.SkinningQuery.ComputeSkinnedPoints`` after
``UsdSkel.BlendShapeQuery.ComputeDeformedPoints``) brought to the world, which
is what ``UsdSkel.BakeSkinning`` and Hydra compute.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from pipeline.errors import InputError

from .character import Character, extent_diagonal
from .stage import apply_transform, check_finite, matrix
from .topology import mesh_topology, orientation_flip, triangulate

__all__ = [
    "SKINNING_METHODS",
    "WEIGHT_SUM_TOL",
    "SkelBinding",
    "skel_roots",
    "under_skel_root",
    "skinned_prims",
    "dense_weights",
    "read_skel_mesh",
]

#: Rows of the joint-weight matrix may differ from 1 by this much before a note is made.
WEIGHT_SUM_TOL = 1e-4

#: The values of ``primvars:skel:skinningMethod`` UsdSkel knows.
SKINNING_METHODS = ("classicLinear", "dualQuaternion")


def skel_roots(stage: Usd.Stage) -> list:
    """Every UsdSkel.Root of the stage, in traversal order."""
    return [UsdSkel.Root(p) for p in stage.Traverse() if p.IsA(UsdSkel.Root)]


def under_skel_root(prim: Usd.Prim) -> bool:
    """Whether `prim` or one of its ancestors is a SkelRoot."""
    p = prim
    while p and not p.IsPseudoRoot():
        if p.IsA(UsdSkel.Root):
            return True
        p = p.GetParent()
    return False


@dataclass
class SkelBinding:
    """A prim bound to a skeleton that UsdSkel deforms."""

    prim: Usd.Prim
    skinning: UsdSkel.SkinningQuery
    skel: UsdSkel.SkeletonQuery


def skinned_prims(stage: Usd.Stage, notes: list | None = None) -> dict:
    """prim path -> SkelBinding, for every prim some skeleton binding deforms (in
    traversal order).

    Prims bound to a skeleton that have neither joint influences nor blend shapes (UsdSkel
    leaves them alone) are left out, with a note in `notes`."""
    cache = UsdSkel.Cache()
    out: dict = {}
    seen: set = set()
    for root in skel_roots(stage):
        cache.Populate(root, Usd.PrimDefaultPredicate)
        for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
            skel_query = cache.GetSkelQuery(binding.GetSkeleton())
            for q in binding.GetSkinningTargets():
                path = str(q.GetPrim().GetPath())
                if path in seen:  # nested SkelRoots list a prim more than once
                    continue
                seen.add(path)
                if not (q.HasJointInfluences() or q.HasBlendShapes()):
                    if notes is not None and q.GetPrim().IsA(UsdGeom.Mesh):
                        notes.append(
                            f"skipped {path}: bound to a skeleton but without joint influences "
                            "or blend shapes, so UsdSkel does not deform it"
                        )
                    continue
                out[path] = SkelBinding(q.GetPrim(), q, skel_query)
    return out


def dense_weights(b: SkelBinding, n: int, t0: float, path) -> np.ndarray:
    """(n, m) joint weights in the skeleton's joint order."""
    q, sp = b.skinning, str(b.prim.GetPath())
    skel_joints = [str(j) for j in b.skel.GetJointOrder()]
    m = len(skel_joints)
    if not q.HasJointInfluences():
        return np.zeros((n, m), dtype=np.float64)
    k = int(q.GetNumInfluencesPerComponent())
    interp = str(q.GetInterpolation())
    ji = q.GetJointIndicesPrimvar().Get(t0)
    jw = q.GetJointWeightsPrimvar().Get(t0)
    ji = np.asarray([] if ji is None else ji, dtype=np.int64)
    jw = np.asarray([] if jw is None else jw, dtype=np.float64)
    if k < 1:
        raise InputError("joint influences have elementSize < 1", path=path, key=sp)
    if ji.size != jw.size:
        raise InputError(
            f"primvars:skel:jointIndices has {ji.size} entries but jointWeights has {jw.size}",
            path=path,
            key=sp,
        )
    want = k if interp == "constant" else n * k
    if ji.size != want:
        what = (
            f"'constant' interpolation needs elementSize = {k} entries"
            if interp == "constant"
            else f"{n} points x elementSize {k} = {n * k} entries are needed"
        )
        raise InputError(
            f"joint weights do not match the point count: jointIndices/jointWeights have "
            f"{ji.size} entries, {what}",
            path=path,
            key=sp,
        )
    if interp == "constant":
        ji = np.tile(ji, n)
        jw = np.tile(jw, n)
    local_order = q.GetJointOrder()
    if local_order is not None and len(local_order):
        names = [str(j) for j in local_order]
        lookup = {j: i for i, j in enumerate(skel_joints)}
        missing = [j for j in names if j not in lookup]
        if missing:
            raise InputError(
                f"skel:joints names joints the skeleton {b.skel.GetPrim().GetPath()} does not "
                f"have: {missing[:5]}",
                path=path,
                key=sp,
            )
        remap = np.array([lookup[j] for j in names], dtype=np.int64)
        nj = len(names)
    else:
        remap = None
        nj = m
    if ji.size and (ji.min() < 0 or ji.max() >= nj):
        raise InputError(
            f"primvars:skel:jointIndices must lie in [0, {nj}) (the number of joints)",
            path=path,
            key=sp,
        )
    if remap is not None:
        ji = remap[ji]
    W = np.zeros((n, m), dtype=np.float64)
    rows = np.repeat(np.arange(n), k)
    np.add.at(W, (rows, ji), jw)
    return W


def read_skel_mesh(stage, b: SkelBinding, frames, path, xf_cache, notes) -> Character:
    """The `Character` of a mesh UsdSkel deforms, at `frames` (F,): UsdSkel's own skinned
    points (blend shapes first) in world space, its bind pose, dense weights and the
    joints' world-space skinning transforms (see the module docstring).  Caveats are
    appended to `notes`."""
    prim, q, sq = b.prim, b.skinning, b.skel
    sp = str(prim.GetPath())
    mesh = UsdGeom.Mesh(prim)
    skel_prim = sq.GetPrim()
    t0 = float(frames[0])
    points_q = Usd.AttributeQuery(mesh.GetPointsAttr())
    rest_local = points_q.Get(t0)
    if rest_local is None or len(rest_local) == 0:
        raise InputError("mesh has no points", path=path, key=sp)
    n = len(rest_local)
    joints = tuple(str(j) for j in sq.GetJointOrder())
    lbs = bool(q.HasJointInfluences())
    if lbs and joints and not sq.HasBindPose():
        raise InputError(
            f"skeleton {skel_prim.GetPath()} has no bindTransforms", path=path, key=sp
        )
    W = _checked_weights(b, n, t0, lbs, path, sp, notes)
    method = _skinning_method(q, path, sp)
    blend = _blend_shapes(prim, q, sq, lbs, sp, notes)
    skin = _FrameSkinning(prim, q, sq, points_q, blend, lbs, n, len(joints), t0, path, sp)
    F = frames.size
    primary = np.empty((F, n, 3), dtype=np.float64)
    S = np.zeros((F, len(joints), 4, 4), dtype=np.float64)
    mesh_M = np.empty((F, 4, 4), dtype=np.float64)
    skel_L = np.empty((F, 4, 4), dtype=np.float64)
    for i, t in enumerate(frames):
        primary[i], S[i], mesh_M[i], skel_L[i] = skin.at(float(t), xf_cache)
    rest_local = np.asarray(rest_local, dtype=np.float64).reshape(n, 3)
    if lbs:
        to_world0 = matrix(q.GetGeomBindTransform(t0)) @ skel_L[0]
        # S maps bind-pose skeleton space to posed world; make it act on rest (world) points.
        S = np.linalg.inv(skel_L[0])[None, None] @ S
        parents = np.asarray(sq.GetTopology().GetParentIndices(), dtype=np.int64)
    else:
        to_world0 = mesh_M[0]
        parents = np.full(len(joints), -1, dtype=np.int64)
    rest = apply_transform(rest_local, to_world0)
    check_finite(rest, frames, "rest points", path, sp)
    check_finite(primary, frames, "skinned points", path, sp)
    counts, idx = mesh_topology(mesh, n, path, t0)
    faces = triangulate(counts, idx, orientation_flip(mesh, to_world0))
    return Character(
        prim=sp,
        kind="skel",
        frames=frames.copy(),
        rest_points=rest,
        faces=faces,
        face_vertex_counts=counts,
        face_vertex_indices=idx,
        primary_points=primary,
        mesh_to_world=mesh_M,
        weights=W,
        joint_names=joints,
        skinning_method=method,
        extent_diagonal=extent_diagonal(rest),
        joint_parents=parents,
        skinning_transforms=S if lbs else None,
        skeleton=str(skel_prim.GetPath()),
        has_blend_shapes=bool(q.HasBlendShapes()),
    )


def _checked_weights(b: SkelBinding, n: int, t0: float, lbs: bool, path, sp: str,
                     notes) -> np.ndarray:
    """The dense joint weights (n, m), with a note where they do not sum to 1."""
    W = dense_weights(b, n, t0, path)
    if lbs:
        sums = W.sum(axis=1)
        bad = np.abs(sums - 1.0) > WEIGHT_SUM_TOL
        if bad.any():
            notes.append(
                f"{sp}: joint weights of {int(bad.sum())} of {n} points do not sum to 1 "
                f"(range {sums.min():.4g} to {sums.max():.4g}); kept as authored, as UsdSkel does"
            )
    return W


def _skinning_method(q, path, sp: str) -> str:
    method = str(q.GetSkinningMethod()) or "classicLinear"
    if method not in SKINNING_METHODS:
        raise InputError(
            f"unknown primvars:skel:skinningMethod {method!r} (expected one of "
            f"{SKINNING_METHODS})",
            path=path,
            key=sp,
        )
    return method


def _blend_shapes(prim, q, sq, lbs: bool, sp: str, notes):
    """What applying the mesh's blend shapes needs (in its local space, before
    skinning), or None; notes for blend shapes that move nothing and meshes that have
    only blend shapes."""
    anim = sq.GetAnimQuery()
    blend = None
    if q.HasBlendShapes() and anim:
        bsq = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(prim))
        offsets = bsq.ComputeSubShapePointOffsets()
        if any(len(o) and np.any(np.asarray(o)) for o in offsets):
            blend = (bsq, bsq.ComputeBlendShapePointIndices(), offsets, q.GetBlendShapeMapper())
        else:
            notes.append(f"{sp}: its blend shapes move no points (no nonzero point offsets)")
    if not lbs:
        notes.append(
            f"{sp}: blend shapes only (no joint influences); points stay in the mesh's space"
        )
    return blend


class _FrameSkinning:
    """One frame of a skinned mesh as UsdSkel poses it: blend shapes, then linear blend
    skinning, in world space; and the transforms that go with it."""

    def __init__(self, prim, q, sq, points_q, blend, lbs, n, m, t0, path, sp):
        self.prim, self.q, self.sq, self.points_q = prim, q, sq, points_q
        self.skel_prim = sq.GetPrim()
        self.anim = sq.GetAnimQuery()
        self.blend, self.lbs, self.n, self.m = blend, lbs, n, m
        self.t0, self.path, self.sp = t0, path, sp

    def _error(self, message):
        return InputError(message, path=self.path, key=self.sp)

    def at(self, t: float, xf_cache):
        """(points (n, 3) world, skinning transforms (m, 4, 4) world, mesh to world,
        skeleton to world) at time code ``t``."""
        xf_cache.SetTime(Usd.TimeCode(t))
        mesh_M = matrix(xf_cache.GetLocalToWorldTransform(self.prim))
        skel_L = matrix(xf_cache.GetLocalToWorldTransform(self.skel_prim))
        pts = self.points_q.Get(t)
        if pts is None or len(pts) != self.n:
            got = 0 if pts is None else len(pts)
            raise self._error(f"point count changes over time: {self.n} points at frame "
                              f"{self.t0:g} but {got} at frame {t:g}")
        if self.blend is not None:
            self._apply_blend_shapes(pts, t)
        S = np.zeros((self.m, 4, 4))
        if not self.lbs:
            deformed = np.asarray(pts, dtype=np.float64).reshape(self.n, 3)
            return apply_transform(deformed, mesh_M), S, mesh_M, skel_L
        xforms = self.sq.ComputeSkinningTransforms(t)
        if xforms is None or len(xforms) != self.m:
            raise self._error(f"UsdSkel could not compute the joint transforms of "
                              f"{self.skel_prim.GetPath()} at frame {t:g}")
        if not self.q.ComputeSkinnedPoints(xforms, pts, t):
            raise self._error(f"UsdSkel could not skin the mesh at frame {t:g}")
        skinned = np.asarray(pts, dtype=np.float64).reshape(self.n, 3)
        K = np.asarray(xforms, dtype=np.float64).reshape(self.m, 4, 4)
        return apply_transform(skinned, skel_L), K @ skel_L, mesh_M, skel_L

    def _apply_blend_shapes(self, pts, t: float) -> None:
        bsq, point_indices, offsets, mapper = self.blend
        weights = self.anim.ComputeBlendShapeWeights(t)
        if weights is None or not len(weights):
            return
        if mapper is not None and not mapper.IsNull():
            weights = mapper.Remap(weights)
        sub_w, bs_idx, sub_idx = bsq.ComputeSubShapeWeights(weights)
        if not bsq.ComputeDeformedPoints(sub_w, bs_idx, sub_idx, point_indices, offsets, pts):
            raise self._error(f"UsdSkel could not apply the blend shapes at frame {t:g}")
