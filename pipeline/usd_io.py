"""USD reading and writing: the one module of the project that imports pxr.

Everything that leaves this module is numpy arrays, plain Python values and the
dataclasses below; pxr's CamelCase stays in here.

Conventions
-----------
* Matrices follow USD's row-vector convention: a point ``p`` (3,) maps to
  ``[p, 1] @ M`` with ``M`` (4, 4); the translation is in ``M[3, :3]``.  For a
  batch of points ``P`` (n, 3): ``P @ M[:3, :3] + M[3, :3]``.
* Lengths are in stage units (``StageInfo.meters_per_unit`` metres per unit);
  nothing is rescaled here.
* Frames are USD time codes (float64).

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

How an augmented layer switches skinning off
--------------------------------------------
UsdSkel (``UsdSkel.Cache`` / ``BakeSkinning``, and Hydra's skel scene index) looks
for the ``skel:skeleton`` relationship on the prim first and inherits it from
the ancestors only where it is not authored.  An authored relationship with an
explicitly empty target list (``rel skel:skeleton = None``) therefore binds the
mesh to no skeleton: no skeleton binding lists it as a skinning target, and the
points authored on the mesh are what renders.  Deleting ``SkelBindingAPI`` from
the mesh instead is *worse*: UsdSkel then ignores the mesh's own binding
properties, so the empty relationship is not read and the mesh inherits the
SkelRoot's skeleton again.  The layer keeps the API schema applied and authors
the empty relationship.
"""

from __future__ import annotations

import logging
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt

from pipeline.errors import InputError
from pipeline.report import publish

__all__ = [
    "StageInfo",
    "Character",
    "stage_info",
    "read_characters",
    "read_points",
    "write_augmented_layer",
    "write_mesh_cache",
    "write_skel_asset",
    "read_tet_mesh_prim",
    "world_to_local",
]

log = logging.getLogger(__name__)

#: Attributes on an overridden mesh that describe the primary motion and would be
#: stale next to the new points; `write_augmented_layer` blocks them where authored.
STALE_ATTRIBUTES = ("normals", "primvars:normals", "velocities", "accelerations")

#: Rows of the joint-weight matrix may differ from 1 by this much before a note is made.
WEIGHT_SUM_TOL = 1e-4

_SKINNING_METHODS = ("classicLinear", "dualQuaternion")


# --------------------------------------------------------------------------------------
# Data classes
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StageInfo:
    """Stage-level metadata of a USD file.

    Attributes
    ----------
    path : str
        The file.
    time_codes_per_second : float
    frames_per_second : float
    start, end : float or None
        ``startTimeCode`` / ``endTimeCode``; None when the stage authors no range.
    meters_per_unit : float
    up_axis : str
        ``"Y"`` or ``"Z"``.
    """

    path: str
    time_codes_per_second: float
    frames_per_second: float
    start: float | None
    end: float | None
    meters_per_unit: float
    up_axis: str


@dataclass(eq=False)
class Character:
    """One skinned or point-cached mesh read from a USD stage.

    All arrays are float64 except the index arrays (int64).  F frames, n points,
    m joints.  Everything is in WORLD space of the stage (stage units) unless said
    otherwise.

    Attributes
    ----------
    prim : str
        The mesh prim path.
    kind : str
        ``"skel"`` (deformed by UsdSkel) or ``"points"`` (a point cache).
    frames : (F,) float
        The time codes read.
    rest_points : (n, 3) float
        Bind-pose points in world space.  Skel: the mesh points at the first frame
        with blend shapes off, times the geomBindTransform, times the skeleton's
        local-to-world at the first frame (for a blend-shape-only mesh: the mesh
        points times the mesh's local-to-world at the first frame).  Point cache:
        the cached points at the first frame.
    faces : (f, 3) int
        Fan triangulation of the polygons, wound right-handed (counter-clockwise
        seen from outside) in world space whatever the mesh's ``orientation`` and
        any mirroring transform.
    face_vertex_counts, face_vertex_indices : (p,), (q,) int
        The mesh topology as authored.
    primary_points : (F, n, 3) float
        The primary motion in world space: UsdSkel's skinned points (blend shapes
        included) or the cached points.
    mesh_to_world : (F, 4, 4) float
        The mesh prim's local-to-world per frame, row-vector convention
        (``world = local @ M[:3, :3] + M[3, :3]``).  Use `world_to_local` with it
        to turn world-space points into what `write_augmented_layer` takes.  For a
        skel mesh UsdSkel ignores this transform while skinning; it matters once the
        skinning is switched off.
    weights : (n, m) float or None
        Dense joint weights per point in the skeleton's joint order, from
        ``primvars:skel:jointIndices`` / ``jointWeights`` (elementSize honoured,
        'constant' interpolation expanded to every point, a mesh-level
        ``skel:joints`` mapped onto the skeleton's joints).  As authored: not
        renormalised.  None for point caches.
    joint_names : tuple of str, (m,)
        The skeleton's joint paths (``"hip/spine"``); empty for point caches.
    skinning_method : str or None
        ``"classicLinear"`` or ``"dualQuaternion"``; None for point caches.
    extent_diagonal : float
        Length of the bounding-box diagonal of ``rest_points``.
    joint_parents : (m,) int or None
        Parent index of each joint (-1 for a root); None for point caches.
    skinning_transforms : (F, m, 4, 4) float or None
        World-space skinning transform of each joint per frame, such that for
        linear blend skinning without blend shapes
        ``primary_points[f, i] = sum_j weights[i, j] * [rest_points[i], 1] @ S[f, j]``.
        None for point caches.
    skeleton : str or None
        The Skeleton prim path; None for point caches.
    has_blend_shapes : bool
        Whether the mesh is bound to blend shapes (UsdSkel applies them before skinning).
    meters_per_unit : float
        The stage's units.
    """

    prim: str
    kind: str
    frames: np.ndarray
    rest_points: np.ndarray
    faces: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    primary_points: np.ndarray
    mesh_to_world: np.ndarray
    weights: np.ndarray | None
    joint_names: tuple
    skinning_method: str | None
    extent_diagonal: float
    joint_parents: np.ndarray | None = None
    skinning_transforms: np.ndarray | None = None
    skeleton: str | None = None
    has_blend_shapes: bool = False
    meters_per_unit: float = 1.0

    @property
    def n_points(self) -> int:
        return int(self.rest_points.shape[0])

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])


# --------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------


def _open_stage(path) -> Usd.Stage:
    """Open a stage read-only, turning every failure into an InputError naming the file."""
    p = Path(path)
    if not p.exists():
        raise InputError("file not found", path=p)
    if not p.is_file():
        raise InputError("not a file", path=p)
    try:
        stage = Usd.Stage.Open(str(p))
    except Tf.ErrorException as exc:
        msg = " ".join(str(exc).split())
        raise InputError(f"cannot be read as USD ({msg})", path=p) from None
    if stage is None:
        raise InputError("cannot be read as USD", path=p)
    return stage


def _info_of(stage: Usd.Stage, path) -> StageInfo:
    has_range = stage.HasAuthoredTimeCodeRange()
    up = str(UsdGeom.GetStageUpAxis(stage))
    return StageInfo(
        path=str(path),
        time_codes_per_second=float(stage.GetTimeCodesPerSecond()),
        frames_per_second=float(stage.GetFramesPerSecond()),
        start=float(stage.GetStartTimeCode()) if has_range else None,
        end=float(stage.GetEndTimeCode()) if has_range else None,
        meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
        up_axis=up,
    )


def _mat(m: Gf.Matrix4d) -> np.ndarray:
    return np.array(m, dtype=np.float64).reshape(4, 4)


def _apply(P: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Row-vector transform of points P (n, 3) by M (4, 4)."""
    with np.errstate(invalid="ignore", over="ignore"):  # NaN input is reported by the caller
        return P @ M[:3, :3] + M[3, :3]


def world_to_local(points_world, mesh_to_world) -> np.ndarray:
    """World-space points to a mesh's local space, frame by frame.

    Parameters
    ----------
    points_world : (F, n, 3) float
    mesh_to_world : (F, 4, 4) float
        Row-vector local-to-world per frame (`Character.mesh_to_world`).

    Returns
    -------
    (F, n, 3) float64
    """
    P = np.asarray(points_world, dtype=np.float64)
    M = np.asarray(mesh_to_world, dtype=np.float64)
    if P.ndim != 3 or P.shape[2] != 3 or M.shape != (P.shape[0], 4, 4):
        raise ValueError(
            f"world_to_local: points {P.shape} and transforms {M.shape} must be (F, n, 3) "
            "and (F, 4, 4)"
        )
    Minv = np.linalg.inv(M)
    return np.einsum("fnk,fkl->fnl", P, Minv[:, :3, :3]) + Minv[:, None, 3, :3]


def _check_frames(frames, path) -> np.ndarray:
    f = np.asarray(frames, dtype=np.float64).reshape(-1)
    if f.size == 0:
        raise InputError("no frames given", path=path)
    if not np.all(np.isfinite(f)):
        raise InputError(f"frames must be finite time codes, got {list(f)}", path=path)
    return f


def _default_frames(stage: Usd.Stage, sample_times: Iterable[float]) -> np.ndarray:
    """Every integer time code of the stage's range, else the union of samples, else one."""
    if stage.HasAuthoredTimeCodeRange():
        a, b = stage.GetStartTimeCode(), stage.GetEndTimeCode()
        lo, hi = math.ceil(a - 1e-9), math.floor(b + 1e-9)
        if hi >= lo:
            return np.arange(lo, hi + 1, dtype=np.float64)
        return np.array([float(a)])
    times = sorted({float(t) for t in sample_times})
    if times:
        return np.asarray(times, dtype=np.float64)
    return np.array([float(stage.GetStartTimeCode())])


def _triangulate(counts: np.ndarray, indices: np.ndarray, flip: bool) -> np.ndarray:
    """Fan triangulation (f, 3) of polygons given as counts / flat indices."""
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    ntri = np.maximum(counts - 2, 0)
    poly = np.repeat(np.arange(counts.size), ntri)
    k = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    s = starts[poly]
    a, b, c = indices[s], indices[s + k + 1], indices[s + k + 2]
    tri = np.stack([a, c, b] if flip else [a, b, c], axis=1)
    return tri.astype(np.int64, copy=False)


def _topology(mesh: UsdGeom.Mesh, n: int, path, frame: float):
    prim_path = str(mesh.GetPath())
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(frame) or [], dtype=np.int64)
    idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(frame) or [], dtype=np.int64)
    if counts.size == 0:
        raise InputError("mesh has no faces (faceVertexCounts is empty)", path=path, key=prim_path)
    if int(counts.sum()) != idx.size:
        raise InputError(
            f"faceVertexCounts sum to {int(counts.sum())} but there are {idx.size} "
            "faceVertexIndices",
            path=path,
            key=prim_path,
        )
    if np.any(counts < 3):
        raise InputError("a face has fewer than 3 vertices", path=path, key=prim_path)
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise InputError(
            f"faceVertexIndices must lie in [0, {n}) (the point count)", path=path, key=prim_path
        )
    return counts, idx


def _orientation_flip(mesh: UsdGeom.Mesh, linear: np.ndarray) -> bool:
    """Whether triangles must be reversed to be right-handed in world space."""
    left = mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
    mirrored = float(np.linalg.det(linear[:3, :3])) < 0.0
    return bool(left) != mirrored


def _extent_diagonal(P: np.ndarray) -> float:
    if P.shape[0] == 0:
        return 0.0
    return float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))


def _check_finite(arr: np.ndarray, frames: np.ndarray, what: str, path, prim: str):
    """InputError naming the first frame and point where `arr` is NaN or inf."""
    if arr.size == 0:
        return
    flat = arr.reshape(arr.shape[0], -1)
    # NaN and inf propagate through min / max: a fast pass, the search only on failure.
    if np.isfinite(flat.min(axis=1)).all() and np.isfinite(flat.max(axis=1)).all():
        return
    bad = ~np.isfinite(arr)
    if bad.any():
        if arr.ndim == 3:
            f = int(np.nonzero(bad.any(axis=(1, 2)))[0][0])
            i = int(np.nonzero(bad[f].any(axis=1))[0][0])
            raise InputError(
                f"{what} are not finite (NaN or inf) at frame {frames[f]:g}, point {i}",
                path=path,
                key=prim,
            )
        i = int(np.nonzero(bad.reshape(arr.shape[0], -1).any(axis=1))[0][0])
        raise InputError(f"{what} are not finite (NaN or inf) at point {i}", path=path, key=prim)


def _skel_roots(stage: Usd.Stage) -> list:
    return [UsdSkel.Root(p) for p in stage.Traverse() if p.IsA(UsdSkel.Root)]


def _under_skel_root(prim: Usd.Prim) -> bool:
    p = prim
    while p and not p.IsPseudoRoot():
        if p.IsA(UsdSkel.Root):
            return True
        p = p.GetParent()
    return False


# --------------------------------------------------------------------------------------
# Public: stage_info
# --------------------------------------------------------------------------------------


def stage_info(path) -> StageInfo:
    """Stage metadata of a USD file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    StageInfo

    Raises
    ------
    InputError
        The file is missing or cannot be read as USD.
    """
    return _info_of(_open_stage(path), path)


# --------------------------------------------------------------------------------------
# Public: read_characters
# --------------------------------------------------------------------------------------


@dataclass
class _Bound:
    """A prim bound to a skeleton that UsdSkel deforms."""

    prim: Usd.Prim
    skinning: UsdSkel.SkinningQuery
    skel: UsdSkel.SkeletonQuery


def _skinned_prims(stage: Usd.Stage, notes: list | None = None) -> dict:
    """prim path -> _Bound, for every prim some skeleton binding deforms (in traversal order).

    Prims bound to a skeleton that have neither joint influences nor blend shapes (UsdSkel
    leaves them alone) are left out, with a note in `notes`."""
    cache = UsdSkel.Cache()
    out: dict = {}
    seen: set = set()
    for root in _skel_roots(stage):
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
                out[path] = _Bound(q.GetPrim(), q, skel_query)
    return out


def read_characters(path, prims: Sequence[str] | None = None, frames=None):
    """Read the skinned and point-cached meshes of a USD file.

    Parameters
    ----------
    path : str or os.PathLike
        A USD file (.usd, .usda, .usdc, .usdz).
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
    stage = _open_stage(path)
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    notes: list[str] = []
    bound = _skinned_prims(stage, notes if prims is None else None)

    selected: list[tuple[Usd.Prim, _Bound | None]] = []
    if prims is None:
        for p, b in bound.items():
            if not b.prim.IsA(UsdGeom.Mesh):
                notes.append(f"skipped {p}: {b.prim.GetTypeName() or 'untyped prim'} is not a mesh")
                continue
            selected.append((b.prim, b))
        if not selected:
            raise InputError(
                "no skinned meshes found under any SkelRoot; name point-cached meshes with "
                "`prims` (the config's characters[].prim)",
                path=path,
            )
    else:
        if isinstance(prims, str):
            prims = [prims]
        for p in prims:
            sp = str(p)
            if not Sdf.Path.IsValidPathString(sp) or not Sdf.Path(sp).IsAbsolutePath():
                raise InputError("not a valid absolute prim path", path=path, key=sp)
            prim = stage.GetPrimAtPath(sp)
            if not prim or not prim.IsValid():
                raise InputError("no such prim in the stage", path=path, key=sp)
            if not prim.IsA(UsdGeom.Mesh):
                raise InputError(
                    f"is a {prim.GetTypeName() or 'untyped prim'}, not a Mesh", path=path, key=sp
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
        fr = _default_frames(stage, samples)
    else:
        fr = _check_frames(frames, path)

    chars = []
    xf_cache = UsdGeom.XformCache()
    for prim, b in selected:
        if b is None:
            ch = _read_point_cache(stage, prim, fr, path, xf_cache, notes)
        else:
            ch = _read_skel_mesh(stage, b, fr, path, xf_cache, notes)
        ch.meters_per_unit = mpu
        chars.append(ch)
    for note in notes:
        log.debug("%s: %s", path, note)
    return chars, notes


def _read_local_points(attr: Usd.Attribute, frames: np.ndarray, path, prim: str) -> np.ndarray:
    """(F, n, 3) float64 points of `attr` as composed, one Get per frame."""
    q = Usd.AttributeQuery(attr)
    first = q.Get(float(frames[0]))
    if first is None:
        raise InputError("mesh has no points", path=path, key=prim)
    n = len(first)
    out = np.empty((frames.size, n, 3), dtype=np.float64)
    out[0] = np.asarray(first, dtype=np.float64).reshape(n, 3)
    for i in range(1, frames.size):
        v = q.Get(float(frames[i]))
        if v is None or len(v) != n:
            got = 0 if v is None else len(v)
            raise InputError(
                f"point count changes over time: {n} points at frame {frames[0]:g} but "
                f"{got} at frame {frames[i]:g}; a point cache needs fixed topology",
                path=path,
                key=prim,
            )
        out[i] = np.asarray(v, dtype=np.float64).reshape(n, 3)
    return out


def _mesh_to_world(prim: Usd.Prim, frames: np.ndarray, xf_cache: UsdGeom.XformCache):
    M = np.empty((frames.size, 4, 4), dtype=np.float64)
    for i, t in enumerate(frames):
        xf_cache.SetTime(Usd.TimeCode(float(t)))
        M[i] = _mat(xf_cache.GetLocalToWorldTransform(prim))
    return M


def _read_point_cache(stage, prim, frames, path, xf_cache, notes) -> Character:
    sp = str(prim.GetPath())
    mesh = UsdGeom.Mesh(prim)
    attr = mesh.GetPointsAttr()
    if not attr.GetNumTimeSamples():
        notes.append(
            f"{sp}: no skeleton deforms it and its points are not time-sampled; "
            "read as a static point cache"
        )
    local = _read_local_points(attr, frames, path, sp)
    M = _mesh_to_world(prim, frames, xf_cache)
    world = local  # transformed in place where the mesh is not at the world origin
    eye = np.eye(4)
    for i in range(frames.size):
        if not np.array_equal(M[i], eye):
            world[i] = _apply(local[i], M[i])
    _check_finite(world, frames, "points", path, sp)
    n = world.shape[1]
    counts, idx = _topology(mesh, n, path, float(frames[0]))
    faces = _triangulate(counts, idx, _orientation_flip(mesh, M[0]))
    rest = world[0].copy()
    return Character(
        prim=sp,
        kind="points",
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
        extent_diagonal=_extent_diagonal(rest),
    )


def _dense_weights(b: _Bound, n: int, t0: float, path) -> np.ndarray:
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


def _read_skel_mesh(stage, b: _Bound, frames, path, xf_cache, notes) -> Character:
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
    m = len(joints)
    lbs = bool(q.HasJointInfluences())
    if lbs and m and not sq.HasBindPose():
        raise InputError(
            f"skeleton {skel_prim.GetPath()} has no bindTransforms", path=path, key=sp
        )
    W = _dense_weights(b, n, t0, path)
    if lbs:
        sums = W.sum(axis=1)
        bad = np.abs(sums - 1.0) > WEIGHT_SUM_TOL
        if bad.any():
            notes.append(
                f"{sp}: joint weights of {int(bad.sum())} of {n} points do not sum to 1 "
                f"(range {sums.min():.4g} to {sums.max():.4g}); kept as authored, as UsdSkel does"
            )
    method = str(q.GetSkinningMethod()) or "classicLinear"
    if method not in _SKINNING_METHODS:
        raise InputError(
            f"unknown primvars:skel:skinningMethod {method!r} (expected one of "
            f"{_SKINNING_METHODS})",
            path=path,
            key=sp,
        )

    # Blend shapes (applied in the mesh's local space, before skinning).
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

    G = _mat(q.GetGeomBindTransform(t0))
    if lbs:
        topo = sq.GetTopology()
        parents = np.asarray(topo.GetParentIndices(), dtype=np.int64)
    else:
        parents = np.full(m, -1, dtype=np.int64)

    F = frames.size
    primary = np.empty((F, n, 3), dtype=np.float64)
    S = np.zeros((F, m, 4, 4), dtype=np.float64)
    mesh_M = np.empty((F, 4, 4), dtype=np.float64)
    skel_L = np.empty((F, 4, 4), dtype=np.float64)
    for i, t in enumerate(frames):
        t = float(t)
        xf_cache.SetTime(Usd.TimeCode(t))
        mesh_M[i] = _mat(xf_cache.GetLocalToWorldTransform(prim))
        skel_L[i] = _mat(xf_cache.GetLocalToWorldTransform(skel_prim))
        pts = points_q.Get(t)
        if pts is None or len(pts) != n:
            got = 0 if pts is None else len(pts)
            raise InputError(
                f"point count changes over time: {n} points at frame {t0:g} but {got} at "
                f"frame {t:g}",
                path=path,
                key=sp,
            )
        if blend is not None:
            bsq, point_indices, offsets, mapper = blend
            weights = anim.ComputeBlendShapeWeights(t)
            if weights is not None and len(weights):
                if mapper is not None and not mapper.IsNull():
                    weights = mapper.Remap(weights)
                sub_w, bs_idx, sub_idx = bsq.ComputeSubShapeWeights(weights)
                ok = bsq.ComputeDeformedPoints(sub_w, bs_idx, sub_idx, point_indices, offsets, pts)
                if not ok:
                    raise InputError(
                        f"UsdSkel could not apply the blend shapes at frame {t:g}",
                        path=path,
                        key=sp,
                    )
        if lbs:
            xforms = sq.ComputeSkinningTransforms(t)
            if xforms is None or len(xforms) != m:
                raise InputError(
                    f"UsdSkel could not compute the joint transforms of "
                    f"{skel_prim.GetPath()} at frame {t:g}",
                    path=path,
                    key=sp,
                )
            if not q.ComputeSkinnedPoints(xforms, pts, t):
                raise InputError(
                    f"UsdSkel could not skin the mesh at frame {t:g}", path=path, key=sp
                )
            primary[i] = _apply(np.asarray(pts, dtype=np.float64).reshape(n, 3), skel_L[i])
            K = np.asarray(xforms, dtype=np.float64).reshape(m, 4, 4)
            S[i] = K @ skel_L[i]
        else:
            primary[i] = _apply(np.asarray(pts, dtype=np.float64).reshape(n, 3), mesh_M[i])

    rest_local = np.asarray(rest_local, dtype=np.float64).reshape(n, 3)
    if lbs:
        to_world0 = G @ skel_L[0]
        rest = _apply(rest_local, to_world0)
        # S maps bind-pose skeleton space to posed world; make it act on rest (world) points.
        S = np.linalg.inv(skel_L[0])[None, None] @ S
    else:
        to_world0 = mesh_M[0]
        rest = _apply(rest_local, to_world0)
    _check_finite(rest, frames, "rest points", path, sp)
    _check_finite(primary, frames, "skinned points", path, sp)
    counts, idx = _topology(mesh, n, path, t0)
    faces = _triangulate(counts, idx, _orientation_flip(mesh, to_world0))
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
        extent_diagonal=_extent_diagonal(rest),
        joint_parents=parents,
        skinning_transforms=S if lbs else None,
        skeleton=str(skel_prim.GetPath()),
        has_blend_shapes=bool(q.HasBlendShapes()),
    )


# --------------------------------------------------------------------------------------
# Public: read_points
# --------------------------------------------------------------------------------------


def read_points(path, prim: str, frames) -> np.ndarray:
    """Composed points of a point-based prim in its LOCAL space.

    This is what the stage authors (an augmented layer's points, or a mesh's rest
    points when it is skinned), not what UsdSkel would skin.

    Parameters
    ----------
    path : str or os.PathLike
    prim : str
        A UsdGeom.PointBased prim (Mesh, BasisCurves, Points...).
    frames : sequence of float
        Time codes.

    Returns
    -------
    (F, n, 3) float64

    Raises
    ------
    InputError
        Missing file or prim, a prim without points, a point count that changes.
    """
    stage = _open_stage(path)
    fr = _check_frames(frames, path)
    p = stage.GetPrimAtPath(str(prim)) if Sdf.Path.IsValidPathString(str(prim)) else None
    if not p or not p.IsValid():
        raise InputError("no such prim in the stage", path=path, key=str(prim))
    if not p.IsA(UsdGeom.PointBased):
        raise InputError(
            f"is a {p.GetTypeName() or 'untyped prim'}, not a mesh", path=path, key=str(prim)
        )
    return _read_local_points(UsdGeom.PointBased(p).GetPointsAttr(), fr, path, str(prim))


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
    stage = _open_stage(path)
    skinned = _skinned_prims(stage)
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    if frames is None:
        times = set()
        for p in meshes:
            times.update(UsdGeom.Mesh(p).GetPointsAttr().GetTimeSamples())
        fr = _default_frames(stage, times)
    else:
        fr = _check_frames(frames, path)
    chars, _ = read_characters(path, prims=list(skinned), frames=fr) if skinned else ([], [])
    out = {c.prim: c.primary_points for c in chars}
    xf_cache = UsdGeom.XformCache()
    for p in meshes:
        key = str(p.GetPath())
        if key in out:
            continue
        local = _read_local_points(UsdGeom.Mesh(p).GetPointsAttr(), fr, path, key)
        M = _mesh_to_world(p, fr, xf_cache)
        out[key] = np.einsum("fni,fij->fnj", local, M[:, :3, :3]) + M[:, None, 3, :3]
    return fr, out


# --------------------------------------------------------------------------------------
# Public: write_augmented_layer
# --------------------------------------------------------------------------------------


def _file_format(out: Path) -> str:
    ext = out.suffix.lower()
    if ext in (".usdc", ".usd"):
        return "usdc"
    if ext == ".usda":
        return "usda"
    raise InputError(
        f"unsupported output extension {out.suffix!r}: use .usd or .usdc (binary) or .usda (text)",
        path=out,
    )


def check_output_path(out_path, input_path=None) -> None:
    """Raise InputError now, before any simulating, for an output that cannot be written:
    an unsupported extension, the input itself, or a folder that cannot be made."""
    out = Path(out_path)
    _file_format(out)
    if input_path is not None:
        inp = Path(input_path)
        if out.resolve() == inp.resolve() or (out.exists() and inp.exists()
                                              and os.path.samefile(out, inp)):
            raise InputError("the output would overwrite the input; choose another output "
                             "path", path=out)
    parent = out.resolve().parent
    while not parent.exists():
        parent = parent.parent
    if not os.access(parent, os.W_OK):
        raise InputError(f"cannot write the output: {parent} is not writable", path=out)


def _relative_asset_path(target: Path, anchor_dir: Path) -> str:
    """`target` relative to `anchor_dir` ("./x.usd", "../in/x.usd"), or absolute when the
    two share nothing but the filesystem root (a path up through "/" breaks on any move)."""
    try:
        common = Path(os.path.commonpath([target, anchor_dir]))
        rel = os.path.relpath(target, anchor_dir)
    except ValueError:  # different drives on Windows
        return target.as_posix()
    if common == Path(common.anchor):
        return target.as_posix()
    rel = Path(rel).as_posix()
    return rel if rel.startswith("../") else "./" + rel


def _vt_value(v):
    """A customLayerData value USD can store."""
    if isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    if isinstance(v, Mapping):
        return {str(k): _vt_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        items = [x.item() if isinstance(x, np.generic) else x for x in v]
        if all(isinstance(x, str) for x in items):
            return Vt.StringArray(items)
        if all(isinstance(x, int) and not isinstance(x, bool) for x in items):
            return Vt.Int64Array(items)
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in items):
            return Vt.DoubleArray([float(x) for x in items])
        return Vt.StringArray([str(x) for x in items])
    if v is None:
        return ""
    return str(v)


def _write_layer_atomically(layer: Sdf.Layer, out: Path, fmt: str) -> None:
    """Export `layer` to a temporary file beside `out`, then rename it over `out`.

    On any failure the temporary file is removed and `out` is left as it was; OS and USD
    write errors become an InputError naming `out`."""
    tmp = None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{out.name}.", suffix=f".tmp{out.suffix}", dir=out.parent
        )
        os.close(fd)
        try:
            ok = layer.Export(tmp, args={"format": fmt})
        except Tf.ErrorException as exc:
            raise OSError(" ".join(str(exc).split())) from None
        if not ok:
            raise OSError("USD could not export the layer")
        publish(tmp, out)
        tmp = None
    except OSError as exc:
        raise InputError(f"cannot write the output ({exc})", path=out) from exc
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
    # A layer of that name already open in this process would be stale.
    existing = Sdf.Layer.Find(str(out))
    if existing:
        existing.Reload(force=True)


def write_augmented_layer(
    out_path,
    input_path,
    overrides: Mapping[str, np.ndarray],
    frames,
    time_codes_per_second: float | None = None,
    custom_data: Mapping | None = None,
    flatten: bool = False,
    block_stale: bool = True,
) -> Path:
    """Write the augmented points of some meshes as a USD layer over the input.

    The layer sublayers the input (a relative path where possible) and holds only
    ``over`` specs: per frame ``points`` and ``extent`` of each overridden mesh.
    For a mesh under a SkelRoot it also authors an empty ``skel:skeleton``
    relationship, which binds it to no skeleton, so that UsdSkel and Hydra stop
    skinning it and the baked points render (see the module docstring).  Where
    authored, ``normals``, ``primvars:normals``, ``velocities`` and
    ``accelerations`` of the mesh are blocked (`STALE_ATTRIBUTES`): they describe
    the primary motion, and renderers recompute normals from the points.

    The stage metadata (startTimeCode, endTimeCode, timeCodesPerSecond,
    framesPerSecond, metersPerUnit, upAxis, defaultPrim) is copied from the input;
    an input without a time range gets the range of `frames`.

    Note: since skinning is off for the overridden meshes, outside `frames` their
    points hold the first / last sample: write every frame that renders.

    Parameters
    ----------
    out_path : str or os.PathLike
        ``.usdc`` / ``.usd`` (binary crate) or ``.usda`` (text).  Written to a
        temporary file in the same folder, then renamed over `out_path`: on any
        error `out_path` is left as it was and the temporary file is removed.
    input_path : str or os.PathLike
        The input stage; never modified.
    overrides : mapping of str to (F, n, 3) float
        Mesh prim path -> points per frame in the mesh's LOCAL space (use
        `world_to_local` with `Character.mesh_to_world`).  Stored as float32 unless
        the input's points are double.
    frames : (F,) float
        Time codes of the samples, distinct.
    time_codes_per_second : float, optional
        Must equal the input's when given (a different value would make USD rescale
        the input's time samples under the layer).
    custom_data : mapping, optional
        Stored as the layer's customLayerData (tool version, config hash, input...).
    flatten : bool
        Write a standalone flattened stage instead of a layer over the input.
    block_stale : bool
        Block the `STALE_ATTRIBUTES` of the overridden meshes (default True).

    Returns
    -------
    Path
        `out_path`.

    Raises
    ------
    InputError
        Unreadable input, a prim that is missing or not a Mesh, arrays of the wrong
        shape or with NaN/inf, repeated frames, an output path equal to the input,
        an unsupported extension, a conflicting time_codes_per_second.
    """
    out = Path(out_path)
    inp = Path(input_path)
    fmt = _file_format(out)
    stage = _open_stage(inp)
    if out.exists() and os.path.samefile(out, inp) or out.resolve() == inp.resolve():
        raise InputError(
            "the output would overwrite the input; choose another output path", path=out
        )
    fr = _check_frames(frames, inp)
    if np.unique(fr).size != fr.size:
        raise InputError("frames must be distinct time codes", path=out)
    in_tcps = float(stage.GetTimeCodesPerSecond())
    if time_codes_per_second is not None and not math.isclose(
        float(time_codes_per_second), in_tcps, rel_tol=1e-9
    ):
        raise InputError(
            f"time_codes_per_second {time_codes_per_second} differs from the input's {in_tcps}: "
            "USD would rescale the input's animation under the new layer",
            path=inp,
        )
    if not overrides:
        raise InputError("nothing to write: no overrides given", path=out)

    # Validate everything before writing anything.
    plan = []
    for prim_path, pts in overrides.items():
        sp = str(prim_path)
        prim = stage.GetPrimAtPath(sp) if Sdf.Path.IsValidPathString(sp) else None
        if not prim or not prim.IsValid():
            raise InputError("no such prim in the input stage", path=inp, key=sp)
        if not prim.IsA(UsdGeom.Mesh):
            raise InputError(
                f"is a {prim.GetTypeName() or 'untyped prim'}, not a Mesh", path=inp, key=sp
            )
        points_attr = UsdGeom.Mesh(prim).GetPointsAttr()
        type_name = points_attr.GetTypeName()
        double = type_name == Sdf.ValueTypeNames.Point3dArray
        if type_name not in (
            Sdf.ValueTypeNames.Point3fArray,
            Sdf.ValueTypeNames.Point3dArray,
            Sdf.ValueTypeNames.Float3Array,
            Sdf.ValueTypeNames.Vector3fArray,
        ):
            type_name = Sdf.ValueTypeNames.Point3fArray
        rest = points_attr.Get(float(fr[0]))
        n = 0 if rest is None else len(rest)
        arr = np.asarray(pts)
        if arr.shape != (fr.size, n, 3):
            raise InputError(
                f"override points have shape {arr.shape}, expected (frames, points, 3) = "
                f"({fr.size}, {n}, 3)",
                path=out,
                key=sp,
            )
        if arr.dtype not in (np.float32, np.float64):
            arr = arr.astype(np.float64)
        arr = np.ascontiguousarray(arr)  # no copy for C-ordered float input
        # NaN and inf propagate through min / max: one fast pass over the flat array.
        flat = arr.reshape(fr.size, -1)
        lo, hi = (flat.min(axis=1), flat.max(axis=1)) if flat.shape[1] else (0.0, 0.0)
        limit = np.finfo(np.float64 if double else np.float32).max
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            _check_finite(arr, fr, "override points", out, sp)  # raises, naming the frame
        if np.any(np.abs(lo) > limit) or np.any(np.abs(hi) > limit):
            raise InputError(
                "override points are too large for the points' precision", path=out, key=sp
            )
        stale = []
        if block_stale:
            for name in STALE_ATTRIBUTES:
                a = prim.GetAttribute(name)
                if a and a.HasAuthoredValue():
                    stale.append((name, a.GetTypeName()))
        plan.append((sp, arr, type_name, double, _under_skel_root(prim), stale))

    layer = Sdf.Layer.CreateAnonymous("secondary" + out.suffix.lower())
    root = stage.GetRootLayer()
    layer.timeCodesPerSecond = in_tcps
    layer.framesPerSecond = float(stage.GetFramesPerSecond())
    if stage.HasAuthoredTimeCodeRange():
        layer.startTimeCode = float(stage.GetStartTimeCode())
        layer.endTimeCode = float(stage.GetEndTimeCode())
    else:
        layer.startTimeCode = float(fr.min())
        layer.endTimeCode = float(fr.max())
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, mpu)
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, str(UsdGeom.GetStageUpAxis(stage)))
    if root.HasDefaultPrim():
        layer.defaultPrim = root.defaultPrim
    if custom_data:
        layer.customLayerData = {str(k): _vt_value(v) for k, v in custom_data.items()}
    layer.subLayerPaths.append(str(inp.resolve()))

    vec = Vt.Vec3fArray.FromNumpy
    vecd = Vt.Vec3dArray.FromNumpy
    with Sdf.ChangeBlock():
        for sp, arr, type_name, double, skinned, stale in plan:
            spec = Sdf.CreatePrimInLayer(layer, sp)  # 'over' specs down to the mesh
            pts_spec = Sdf.AttributeSpec(spec, UsdGeom.Tokens.points, type_name)
            ext_spec = Sdf.AttributeSpec(
                spec, UsdGeom.Tokens.extent, Sdf.ValueTypeNames.Float3Array
            )
            if skinned:
                rel = Sdf.RelationshipSpec(spec, "skel:skeleton", custom=False)
                rel.targetPathList.ClearEditsAndMakeExplicit()
            for name, tn in stale:
                a = Sdf.AttributeSpec(spec, name, tn)
                a.default = Sdf.ValueBlock()
            pp, ep = pts_spec.path, ext_spec.path
            make = vecd if double else vec  # FromNumpy converts float64 to float32 itself
            extent = UsdGeom.PointBased.ComputeExtent
            for i, t in enumerate(fr):
                v = make(arr[i])
                layer.SetTimeSample(pp, float(t), v)
                layer.SetTimeSample(ep, float(t), extent(v))

    if flatten:
        composed = Usd.Stage.Open(layer)
        flat = composed.Flatten()
        if custom_data:
            flat.customLayerData = layer.customLayerData
        _write_layer_atomically(flat, out, fmt)
    else:
        layer.subLayerPaths[0] = _relative_asset_path(inp.resolve(), out.resolve().parent)
        _write_layer_atomically(layer, out, fmt)
    return out


# --------------------------------------------------------------------------------------
# Public: write_mesh_cache
# --------------------------------------------------------------------------------------


def write_mesh_cache(
    out_path,
    prim: str,
    points,
    faces,
    frames,
    time_codes_per_second: float = 24.0,
    custom_data: Mapping | None = None,
    meters_per_unit: float = 1.0,
    up_axis: str = "Y",
) -> Path:
    """Write a standalone point cache: one Mesh with time-sampled points (no input stage).

    For results that have no USD input (the reference scenes).  Ancestors of `prim` are
    defined as Xforms; the first one is the stage's defaultPrim.

    Parameters
    ----------
    out_path : str or os.PathLike
        ``.usdc`` / ``.usd`` (binary) or ``.usda``; written atomically.
    prim : str
        Absolute path of the mesh, e.g. ``"/sphere/render"``.
    points : (F, n, 3) float
        Points per frame (they are the mesh's local and world space).
    faces : (f, k) int, or a (face_vertex_counts, face_vertex_indices) pair
        Polygons: triangles (f, 3), quads, or mixed polygons as counts and indices.
    frames : (F,) float
        Time codes; the stage range is their min..max.
    time_codes_per_second, meters_per_unit, up_axis, custom_data
        Stage metadata and customLayerData.

    Returns
    -------
    Path
    """
    out = Path(out_path)
    fmt = _file_format(out)
    fr = _check_frames(frames, out)
    if np.unique(fr).size != fr.size:
        raise InputError("frames must be distinct time codes", path=out)
    sp = str(prim)
    if not (Sdf.Path.IsValidPathString(sp) and Sdf.Path(sp).IsAbsolutePath()
            and Sdf.Path(sp).IsPrimPath()):
        raise InputError("not a valid absolute prim path", path=out, key=sp)
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 3 or P.shape[0] != fr.size or P.shape[2] != 3:
        raise InputError(
            f"points have shape {P.shape}, expected (frames, points, 3) with {fr.size} frames",
            path=out,
            key=sp,
        )
    _check_finite(P, fr, "points", out, sp)
    n = P.shape[1]
    if isinstance(faces, tuple) and len(faces) == 2:
        counts = np.asarray(faces[0], dtype=np.int64).reshape(-1)
        idx = np.asarray(faces[1], dtype=np.int64).reshape(-1)
    else:
        Fc = np.asarray(faces, dtype=np.int64)
        if Fc.ndim != 2 or Fc.shape[1] < 3:
            raise InputError(f"faces have shape {Fc.shape}, expected (f, 3+)", path=out, key=sp)
        counts, idx = np.full(Fc.shape[0], Fc.shape[1], dtype=np.int64), Fc.reshape(-1)
    bad_index = idx.size and (idx.min() < 0 or idx.max() >= n)
    if counts.sum() != idx.size or np.any(counts < 3) or bad_index:
        raise InputError(f"faces do not index the {n} points", path=out, key=sp)
    if up_axis not in ("Y", "Z"):
        raise InputError("up_axis must be 'Y' or 'Z'", path=out)

    layer = Sdf.Layer.CreateAnonymous("cache" + out.suffix.lower())
    layer.timeCodesPerSecond = float(time_codes_per_second)
    layer.framesPerSecond = float(time_codes_per_second)
    layer.startTimeCode, layer.endTimeCode = float(fr.min()), float(fr.max())
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, float(meters_per_unit))
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, up_axis)
    if custom_data:
        layer.customLayerData = {str(k): _vt_value(v) for k, v in custom_data.items()}
    path = Sdf.Path(sp)
    with Sdf.ChangeBlock():
        spec = Sdf.CreatePrimInLayer(layer, path)
        for p in path.GetPrefixes():
            s = layer.GetPrimAtPath(p)
            s.specifier = Sdf.SpecifierDef
            s.typeName = "Mesh" if p == path else "Xform"
        layer.defaultPrim = path.GetPrefixes()[0].name
        Sdf.AttributeSpec(
            spec, UsdGeom.Tokens.faceVertexCounts, Sdf.ValueTypeNames.IntArray
        ).default = Vt.IntArray(counts.tolist())
        Sdf.AttributeSpec(
            spec, UsdGeom.Tokens.faceVertexIndices, Sdf.ValueTypeNames.IntArray
        ).default = Vt.IntArray(idx.tolist())
        Sdf.AttributeSpec(
            spec, UsdGeom.Tokens.subdivisionScheme, Sdf.ValueTypeNames.Token,
            Sdf.VariabilityUniform,
        ).default = UsdGeom.Tokens.none
        pts = Sdf.AttributeSpec(spec, UsdGeom.Tokens.points, Sdf.ValueTypeNames.Point3fArray)
        ext = Sdf.AttributeSpec(spec, UsdGeom.Tokens.extent, Sdf.ValueTypeNames.Float3Array)
        for i, t in enumerate(fr):
            v = Vt.Vec3fArray.FromNumpy(P[i])
            layer.SetTimeSample(pts.path, float(t), v)
            layer.SetTimeSample(ext.path, float(t), UsdGeom.PointBased.ComputeExtent(v))
    _write_layer_atomically(layer, out, fmt)
    return out


# --------------------------------------------------------------------------------------
# Public: write_skel_asset
# --------------------------------------------------------------------------------------


def _joint_paths(joints: Sequence[str], parents) -> list[str]:
    names = [str(j) for j in joints]
    if parents is None:
        seen = set()
        for j in names:
            parent = j.rsplit("/", 1)[0] if "/" in j else None
            if parent is not None and parent not in seen:
                raise ValueError(f"joint {j!r} comes before its parent {parent!r}")
            seen.add(j)
        return names
    par = np.asarray(parents, dtype=np.int64).reshape(-1)
    if par.size != len(names):
        raise ValueError(f"{par.size} joint parents for {len(names)} joints")
    paths: list[str] = []
    for i, (nm, p) in enumerate(zip(names, par)):
        if "/" in nm:
            raise ValueError(f"joint name {nm!r} contains '/': give leaf names with parents")
        if p >= i:
            raise ValueError(f"joint {i} ({nm!r}) must come after its parent {int(p)}")
        paths.append(nm if p < 0 else f"{paths[p]}/{nm}")
    return paths


def write_skel_asset(
    path,
    *,
    joints: Sequence[str],
    bind_transforms,
    points,
    face_vertex_counts,
    face_vertex_indices,
    joint_indices,
    joint_weights,
    local_transforms=None,
    translations=None,
    rotations=None,
    scales=None,
    frames=None,
    joint_parents=None,
    rest_transforms=None,
    geom_bind_transform=None,
    root_transform=None,
    time_codes_per_second: float = 24.0,
    meters_per_unit: float = 1.0,
    up_axis: str = "Y",
    skinning_method: str = "classicLinear",
    root_path: str = "/Root",
    skeleton_name: str = "Skeleton",
    mesh_name: str = "Body",
) -> str:
    """Write a small UsdSkel asset (SkelRoot, Skeleton, SkelAnimation, one Mesh).

    Parameters (keyword-only; m joints, F frames, n points, k influences per point)
    ----------
    path : str or os.PathLike
        Output file (.usda, .usdc or .usd); written atomically.
    joints : (m,) str
        Joint paths (``"hip"``, ``"hip/spine"``: parents first), or leaf names when
        `joint_parents` is given.
    bind_transforms : (m, 4, 4) float
        Skeleton-space (world, unless `root_transform`) bind transform of each joint.
    points : (n, 3) float
        Mesh points (in the mesh's space; the mesh has no transform of its own).
    face_vertex_counts, face_vertex_indices : int arrays
    joint_indices, joint_weights : (n, k) or (k,)
        Influences per point ('vertex' interpolation), or one set of k influences
        for the whole mesh ('constant': rigid binding).
    local_transforms : (F, m, 4, 4) float, optional
        Joint-local (parent-relative) transforms per frame.  Decomposed by UsdSkel
        into translations (float3), rotations (quatf) and scales (half3: non-unit
        scales lose precision).
    translations, rotations, scales : (F, m, 3), (F, m, 4) (w, x, y, z), (F, m, 3)
        The same, by components (instead of `local_transforms`); scales default to 1.
    frames : (F,) float, optional
        Time codes of the animation; default 1..F.  The stage range is
        frames[0]..frames[-1].
    joint_parents : (m,) int, optional
        Parent index per joint (-1 for a root), with leaf names in `joints`.
    rest_transforms : (m, 4, 4) float, optional
        Joint-local rest transforms; default: derived from the bind transforms.
    geom_bind_transform : (4, 4) float, optional
        Default identity.
    root_transform : (4, 4) float, optional
        A transform on the SkelRoot (row-vector convention).
    time_codes_per_second, meters_per_unit, up_axis, skinning_method
        Stage and skinning settings.
    root_path, skeleton_name, mesh_name : str
        Where the prims go: ``/Root``, ``/Root/Skeleton``, ``/Root/Skeleton/Anim``,
        ``/Root/Body``.

    Returns
    -------
    str
        The mesh prim path.
    """
    out = Path(path)
    fmt = _file_format(out)
    try:
        jpaths = _joint_paths(joints, joint_parents)
        m = len(jpaths)
        bind = np.asarray(bind_transforms, dtype=np.float64)
        if bind.shape != (m, 4, 4):
            raise ValueError(f"bind_transforms has shape {bind.shape}, expected ({m}, 4, 4)")
        if local_transforms is not None:
            L = np.asarray(local_transforms, dtype=np.float64)
            if L.ndim != 4 or L.shape[1:] != (m, 4, 4):
                raise ValueError(f"local_transforms has shape {L.shape}, expected (F, {m}, 4, 4)")
            F = L.shape[0]
        elif translations is not None and rotations is not None:
            Tr = np.asarray(translations, dtype=np.float64)
            R = np.asarray(rotations, dtype=np.float64)
            F = Tr.shape[0]
            Sc = np.ones((F, m, 3)) if scales is None else np.asarray(scales, dtype=np.float64)
            if Tr.shape != (F, m, 3) or R.shape != (F, m, 4) or Sc.shape != (F, m, 3):
                raise ValueError(
                    f"translations {Tr.shape}, rotations {R.shape}, scales {Sc.shape} must be "
                    f"(F, {m}, 3), (F, {m}, 4), (F, {m}, 3)"
                )
            L = None
        else:
            raise ValueError("give local_transforms, or translations and rotations")
        fr = np.arange(1, F + 1, dtype=np.float64) if frames is None else np.asarray(frames, float)
        if fr.shape != (F,):
            raise ValueError(f"{fr.size} frames for {F} animation samples")
        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3:
            raise ValueError(f"points has shape {P.shape}, expected (n, 3)")
        n = P.shape[0]
        counts = np.asarray(face_vertex_counts, dtype=np.int64).reshape(-1)
        fvi = np.asarray(face_vertex_indices, dtype=np.int64).reshape(-1)
        if counts.sum() != fvi.size or (fvi.size and (fvi.min() < 0 or fvi.max() >= n)):
            raise ValueError(
                "face_vertex_counts / face_vertex_indices do not describe faces of the points"
            )
        JI = np.asarray(joint_indices, dtype=np.int64)
        JW = np.asarray(joint_weights, dtype=np.float64)
        if JI.shape != JW.shape:
            raise ValueError(f"joint_indices {JI.shape} and joint_weights {JW.shape} differ")
        if JI.ndim == 1 or (JI.ndim == 2 and JI.shape[0] == 1 and n != 1):
            interp, k = UsdGeom.Tokens.constant, JI.shape[-1]
        elif JI.ndim == 2 and JI.shape[0] == n:
            interp, k = UsdGeom.Tokens.vertex, JI.shape[1]
        else:
            raise ValueError(f"joint_indices has shape {JI.shape}, expected ({n}, k) or (k,)")
        if JI.size and (JI.min() < 0 or JI.max() >= m):
            raise ValueError(f"joint_indices must lie in [0, {m})")
        if skinning_method not in _SKINNING_METHODS:
            raise ValueError(f"skinning_method must be one of {_SKINNING_METHODS}")
        if up_axis not in ("Y", "Z"):
            raise ValueError("up_axis must be 'Y' or 'Z'")
    except ValueError as exc:
        raise InputError(f"write_skel_asset: {exc}", path=out) from None

    stage = Usd.Stage.CreateInMemory("skel" + out.suffix.lower())
    stage.SetStartTimeCode(float(fr[0]))
    stage.SetEndTimeCode(float(fr[-1]))
    stage.SetTimeCodesPerSecond(float(time_codes_per_second))
    stage.SetFramesPerSecond(float(time_codes_per_second))
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis == "Y" else UsdGeom.Tokens.z)

    root = UsdSkel.Root.Define(stage, root_path)
    stage.SetDefaultPrim(root.GetPrim())
    if root_transform is not None:
        op = root.AddTransformOp()
        op.Set(Gf.Matrix4d(np.asarray(root_transform, dtype=np.float64).tolist()))
    skel = UsdSkel.Skeleton.Define(stage, f"{root_path}/{skeleton_name}")
    skel.GetJointsAttr().Set(Vt.TokenArray(jpaths))
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(bind))
    if rest_transforms is None:
        index = {p: i for i, p in enumerate(jpaths)}
        rest = bind.copy()
        for i, p in enumerate(jpaths):
            if "/" in p:
                rest[i] = bind[i] @ np.linalg.inv(bind[index[p.rsplit("/", 1)[0]]])
    else:
        rest = np.asarray(rest_transforms, dtype=np.float64).reshape(m, 4, 4)
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(rest))

    anim = UsdSkel.Animation.Define(stage, f"{root_path}/{skeleton_name}/Anim")
    anim.GetJointsAttr().Set(Vt.TokenArray(jpaths))
    for i, t in enumerate(fr):
        if L is not None:
            anim.SetTransforms(Vt.Matrix4dArray.FromNumpy(L[i]), float(t))
        else:
            anim.GetTranslationsAttr().Set(
                Vt.Vec3fArray.FromNumpy(Tr[i].astype(np.float32)), float(t)
            )
            anim.GetRotationsAttr().Set(
                Vt.QuatfArray([Gf.Quatf(*map(float, q)) for q in R[i]]), float(t)
            )
            anim.GetScalesAttr().Set(
                Vt.Vec3hArray([Gf.Vec3h(*map(float, s)) for s in Sc[i]]), float(t)
            )
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])

    mesh = UsdGeom.Mesh.Define(stage, f"{root_path}/{mesh_name}")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(P.astype(np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts.tolist()))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray(fvi.tolist()))
    mesh.GetSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    extent = np.stack([P.min(0), P.max(0)]).astype(np.float32)
    mesh.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(extent))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(interp == UsdGeom.Tokens.constant, int(k)).Set(
        Vt.IntArray(JI.reshape(-1).tolist())
    )
    binding.CreateJointWeightsPrimvar(interp == UsdGeom.Tokens.constant, int(k)).Set(
        Vt.FloatArray(JW.reshape(-1).tolist())
    )
    G = np.eye(4) if geom_bind_transform is None else np.asarray(geom_bind_transform, float)
    binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(G.tolist()))
    if skinning_method != "classicLinear":
        binding.CreateSkinningMethodAttr().Set(skinning_method)

    _write_layer_atomically(stage.GetRootLayer(), out, fmt)
    return str(mesh.GetPath())


# --------------------------------------------------------------------------------------
# Public: read_tet_mesh_prim
# --------------------------------------------------------------------------------------


def read_tet_mesh_prim(path, prim: str, frame: float | None = None, world: bool = True):
    """Vertices and tetrahedra of a UsdGeom.TetMesh prim.

    Parameters
    ----------
    path : str or os.PathLike
    prim : str
        A TetMesh prim path.
    frame : float, optional
        Time code; default the stage's start time code.
    world : bool
        Return the points in world space (default), else in the prim's local space.

    Returns
    -------
    X : (n, 3) float64
    T : (t, 4) int64
        Vertex indices of each tetrahedron.

    Raises
    ------
    InputError
        Missing file or prim, a prim that is not a TetMesh, indices out of range,
        NaN or inf points.
    """
    stage = _open_stage(path)
    sp = str(prim)
    p = stage.GetPrimAtPath(sp) if Sdf.Path.IsValidPathString(sp) else None
    if not p or not p.IsValid():
        raise InputError("no such prim in the stage", path=path, key=sp)
    tet_type = getattr(UsdGeom, "TetMesh", None)
    if tet_type is None:
        raise InputError(
            "this usd-core has no UsdGeom.TetMesh (needs 24.03 or later)", path=path, key=sp
        )
    if not p.IsA(tet_type):
        raise InputError(
            f"is a {p.GetTypeName() or 'untyped prim'}, not a TetMesh", path=path, key=sp
        )
    t = float(stage.GetStartTimeCode()) if frame is None else float(frame)
    tm = tet_type(p)
    pts = tm.GetPointsAttr().Get(t)
    tets = tm.GetTetVertexIndicesAttr().Get(t)
    if pts is None or len(pts) == 0:
        raise InputError("TetMesh has no points", path=path, key=sp)
    if tets is None or len(tets) == 0:
        raise InputError("TetMesh has no tetVertexIndices", path=path, key=sp)
    X = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    T = np.asarray(tets, dtype=np.int64).reshape(-1, 4)
    if T.min() < 0 or T.max() >= X.shape[0]:
        raise InputError(f"tetVertexIndices must lie in [0, {X.shape[0]})", path=path, key=sp)
    if world:
        M = _mat(UsdGeom.Xformable(p).ComputeLocalToWorldTransform(Usd.TimeCode(t)))
        X = _apply(X, M)
    _check_finite(X, np.array([t]), "TetMesh points", path, sp)
    return X, T
