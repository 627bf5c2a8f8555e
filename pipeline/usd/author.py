"""Authoring small UsdSkel assets (for the demo and for tests) from plain arrays.

A `SkelAsset` describes the asset: one mesh, its skeleton, the joint influences and a
`JointAnimation`; `write_skel_asset` checks it and writes a SkelRoot holding a
Skeleton, its SkelAnimation and the Mesh (`skel_asset_stage`: the same, as an in-memory
stage)::

    asset = SkelAsset(points=P, face_vertex_counts=counts, face_vertex_indices=idx,
                      joints=["hip", "hip/knee"], bind_transforms=bind,
                      joint_indices=JI, joint_weights=JW,
                      animation=JointAnimation(local_transforms=L))
    mesh_prim = write_skel_asset("char.usdc", asset)

Matrices follow USD's row-vector convention (see :mod:`pipeline.usd.stage`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from pipeline.errors import InputError

from .output import file_format, write_layer_atomically
from .skel import SKINNING_METHODS

__all__ = ["JointAnimation", "SkelAsset", "skel_asset_stage", "write_skel_asset"]


@dataclass(frozen=True, eq=False, kw_only=True)
class JointAnimation:
    """Joint-local (parent-relative) animation of m joints over F samples.

    Give `local_transforms`, or `translations` and `rotations` (and optionally
    `scales`).

    Attributes
    ----------
    local_transforms : (F, m, 4, 4) float, optional
        Decomposed by UsdSkel into translations (float3), rotations (quatf) and
        scales (half3: non-unit scales lose precision).
    translations, rotations, scales : (F, m, 3), (F, m, 4) (w, x, y, z), (F, m, 3)
        The same, by components; scales default to 1.
    frames : (F,) float, optional
        Time codes of the samples; default 1..F.  The stage range is
        frames[0]..frames[-1].
    """

    local_transforms: object = None
    translations: object = None
    rotations: object = None
    scales: object = None
    frames: object = None


@dataclass(frozen=True, eq=False, kw_only=True)
class SkelAsset:
    """A small UsdSkel asset: one mesh skinned by one animated skeleton.

    m joints, n points, k influences per point.

    Attributes
    ----------
    points : (n, 3) float
        Mesh points (in the mesh's space; the mesh has no transform of its own).
    face_vertex_counts, face_vertex_indices : int arrays
    joints : (m,) str
        Joint paths (``"hip"``, ``"hip/spine"``: parents first), or leaf names when
        `joint_parents` is given.
    bind_transforms : (m, 4, 4) float
        Skeleton-space (world, unless `root_transform`) bind transform of each joint.
    joint_indices, joint_weights : (n, k) or (k,)
        Influences per point ('vertex' interpolation), or one set of k influences
        for the whole mesh ('constant': rigid binding).
    animation : JointAnimation
    joint_parents : (m,) int, optional
        Parent index per joint (-1 for a root), with leaf names in `joints`.
    rest_transforms : (m, 4, 4) float, optional
        Joint-local rest transforms; default: derived from the bind transforms.
    geom_bind_transform : (4, 4) float, optional
        Default identity.
    root_transform : (4, 4) float, optional
        A transform on the SkelRoot (row-vector convention).
    skinning_method : str
        ``"classicLinear"`` (default) or ``"dualQuaternion"``.
    time_codes_per_second, meters_per_unit, up_axis
        Stage settings (24, 1.0, ``"Y"``).
    root_path, skeleton_name, mesh_name : str
        Where the prims go: ``/Root``, ``/Root/Skeleton``, ``/Root/Skeleton/Anim``,
        ``/Root/Body`` by default.
    primvars : mapping of str to (n,) float, optional
        Per-point primvars of the mesh ('vertex' interpolation), by name without the
        ``primvars:`` namespace: paint maps such as ``{"secondary:mask": m}``; an int
        array is authored as ``int[]`` (region ids), any other as ``float[]``.
    """

    points: object
    face_vertex_counts: object
    face_vertex_indices: object
    joints: Sequence[str]
    bind_transforms: object
    joint_indices: object
    joint_weights: object
    animation: JointAnimation
    joint_parents: object = None
    rest_transforms: object = None
    geom_bind_transform: object = None
    root_transform: object = None
    skinning_method: str = "classicLinear"
    time_codes_per_second: float = 24.0
    meters_per_unit: float = 1.0
    up_axis: str = "Y"
    root_path: str = "/Root"
    skeleton_name: str = "Skeleton"
    mesh_name: str = "Body"
    primvars: object = None


def write_skel_asset(path, asset: SkelAsset) -> str:
    """Write `asset` as a UsdSkel asset (SkelRoot, Skeleton, SkelAnimation, one Mesh).

    Parameters
    ----------
    path : str or os.PathLike
        Output file (.usda, .usdc or .usd); written atomically.
    asset : SkelAsset

    Returns
    -------
    str
        The mesh prim path.

    Raises
    ------
    InputError
        An unsupported extension, or arrays that do not fit together (naming `path`);
        nothing is written then.
    """
    out = Path(path)
    fmt = file_format(out)
    try:
        arrays = _checked(asset)
    except ValueError as exc:
        raise InputError(f"write_skel_asset: {exc}", path=out) from None

    stage, mesh = _authored(asset, arrays, out.suffix.lower())
    write_layer_atomically(stage.GetRootLayer(), out, fmt)
    return mesh


def skel_asset_stage(asset: SkelAsset) -> Usd.Stage:
    """`asset` as an in-memory stage (what `write_skel_asset` writes; no file).

    The mesh is at ``asset.root_path + "/" + asset.mesh_name``.

    Raises
    ------
    InputError
        Arrays that do not fit together.
    """
    try:
        arrays = _checked(asset)
    except ValueError as exc:
        raise InputError(f"skel_asset_stage: {exc}") from None
    return _authored(asset, arrays, ".usda")[0]


def _authored(asset: SkelAsset, arrays, tag: str) -> tuple[Usd.Stage, str]:
    """The in-memory stage of a checked asset, and its mesh prim path."""
    stage = _new_stage(tag, asset, arrays.frames)
    _define_root(stage, asset)
    skel = _define_skeleton(stage, asset, arrays)
    _define_animation(stage, skel, asset, arrays)
    mesh = _define_mesh(stage, skel, asset, arrays)
    return stage, str(mesh.GetPath())


# --------------------------------------------------------------------------------------
# Checking the arrays (ValueError; `write_skel_asset` names the file)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Arrays:
    """The arrays of a `SkelAsset`, checked and converted.

    Exactly one of `local` (F, m, 4, 4) and the components `translations` (F, m, 3),
    `rotations` (F, m, 4), `scales` (F, m, 3) is set."""

    joint_paths: list
    bind: np.ndarray
    local: np.ndarray | None
    translations: np.ndarray | None
    rotations: np.ndarray | None
    scales: np.ndarray | None
    frames: np.ndarray
    points: np.ndarray
    counts: np.ndarray
    indices: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    constant: bool
    k: int


def _checked(asset: SkelAsset) -> _Arrays:
    """Every array of `asset` checked against the others, in this order: joints, bind
    transforms, animation, frames, mesh, influences, settings."""
    jpaths = _joint_paths(asset.joints, asset.joint_parents)
    m = len(jpaths)
    bind = np.asarray(asset.bind_transforms, dtype=np.float64)
    if bind.shape != (m, 4, 4):
        raise ValueError(f"bind_transforms has shape {bind.shape}, expected ({m}, 4, 4)")
    L, Tr, R, Sc = _animation_arrays(asset.animation, m)
    F = (L if L is not None else Tr).shape[0]
    frames = asset.animation.frames
    fr = np.arange(1, F + 1, dtype=np.float64) if frames is None else np.asarray(frames, float)
    if fr.shape != (F,):
        raise ValueError(f"{fr.size} frames for {F} animation samples")
    P, counts, fvi = _mesh_arrays(asset)
    JI, JW, constant, k = _influences(asset, P.shape[0], m)
    if asset.skinning_method not in SKINNING_METHODS:
        raise ValueError(f"skinning_method must be one of {SKINNING_METHODS}")
    if asset.up_axis not in ("Y", "Z"):
        raise ValueError("up_axis must be 'Y' or 'Z'")
    return _Arrays(jpaths, bind, L, Tr, R, Sc, fr, P, counts, fvi, JI, JW, constant, k)


def _joint_paths(joints: Sequence[str], parents) -> list[str]:
    """Joint paths ("hip", "hip/spine") from paths or from leaf names and parents."""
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


def _animation_arrays(anim: JointAnimation, m: int):
    """(local, translations, rotations, scales): the local transforms, or else the three
    components (scales default 1), as float64."""
    if anim.local_transforms is not None:
        L = np.asarray(anim.local_transforms, dtype=np.float64)
        if L.ndim != 4 or L.shape[1:] != (m, 4, 4):
            raise ValueError(f"local_transforms has shape {L.shape}, expected (F, {m}, 4, 4)")
        return L, None, None, None
    if anim.translations is not None and anim.rotations is not None:
        Tr = np.asarray(anim.translations, dtype=np.float64)
        R = np.asarray(anim.rotations, dtype=np.float64)
        F = Tr.shape[0]
        Sc = np.ones((F, m, 3)) if anim.scales is None else np.asarray(anim.scales, np.float64)
        if Tr.shape != (F, m, 3) or R.shape != (F, m, 4) or Sc.shape != (F, m, 3):
            raise ValueError(
                f"translations {Tr.shape}, rotations {R.shape}, scales {Sc.shape} must be "
                f"(F, {m}, 3), (F, {m}, 4), (F, {m}, 3)"
            )
        return None, Tr, R, Sc
    raise ValueError("give local_transforms, or translations and rotations")


def _mesh_arrays(asset: SkelAsset):
    """Points (n, 3) float64 and the face counts and indices (int64) that index them."""
    P = np.asarray(asset.points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"points has shape {P.shape}, expected (n, 3)")
    n = P.shape[0]
    counts = np.asarray(asset.face_vertex_counts, dtype=np.int64).reshape(-1)
    fvi = np.asarray(asset.face_vertex_indices, dtype=np.int64).reshape(-1)
    if counts.sum() != fvi.size or (fvi.size and (fvi.min() < 0 or fvi.max() >= n)):
        raise ValueError(
            "face_vertex_counts / face_vertex_indices do not describe faces of the points"
        )
    return P, counts, fvi


def _influences(asset: SkelAsset, n: int, m: int):
    """(joint_indices, joint_weights, constant, k): the influences, whether they are one
    set for the whole mesh ('constant' interpolation), and their count per point."""
    JI = np.asarray(asset.joint_indices, dtype=np.int64)
    JW = np.asarray(asset.joint_weights, dtype=np.float64)
    if JI.shape != JW.shape:
        raise ValueError(f"joint_indices {JI.shape} and joint_weights {JW.shape} differ")
    if JI.ndim == 1 or (JI.ndim == 2 and JI.shape[0] == 1 and n != 1):
        constant, k = True, JI.shape[-1]
    elif JI.ndim == 2 and JI.shape[0] == n:
        constant, k = False, JI.shape[1]
    else:
        raise ValueError(f"joint_indices has shape {JI.shape}, expected ({n}, k) or (k,)")
    if JI.size and (JI.min() < 0 or JI.max() >= m):
        raise ValueError(f"joint_indices must lie in [0, {m})")
    return JI, JW, constant, int(k)


# --------------------------------------------------------------------------------------
# Authoring the prims
# --------------------------------------------------------------------------------------


def _new_stage(tag: str, asset: SkelAsset, frames: np.ndarray) -> Usd.Stage:
    """An in-memory stage with the asset's time range, rates, units and up axis."""
    stage = Usd.Stage.CreateInMemory("skel" + tag)
    stage.SetStartTimeCode(float(frames[0]))
    stage.SetEndTimeCode(float(frames[-1]))
    stage.SetTimeCodesPerSecond(float(asset.time_codes_per_second))
    stage.SetFramesPerSecond(float(asset.time_codes_per_second))
    UsdGeom.SetStageMetersPerUnit(stage, float(asset.meters_per_unit))
    up = UsdGeom.Tokens.y if asset.up_axis == "Y" else UsdGeom.Tokens.z
    UsdGeom.SetStageUpAxis(stage, up)
    return stage


def _define_root(stage: Usd.Stage, asset: SkelAsset) -> UsdSkel.Root:
    """The SkelRoot, the stage's default prim, with the asset's root transform if any."""
    root = UsdSkel.Root.Define(stage, asset.root_path)
    stage.SetDefaultPrim(root.GetPrim())
    if asset.root_transform is not None:
        op = root.AddTransformOp()
        op.Set(Gf.Matrix4d(np.asarray(asset.root_transform, dtype=np.float64).tolist()))
    return root


def _rest_from_bind(joint_paths: list, bind: np.ndarray) -> np.ndarray:
    """(m, 4, 4) joint-local rest transforms of the bind pose: bind[j] @ inv(bind[parent])."""
    index = {p: i for i, p in enumerate(joint_paths)}
    rest = bind.copy()
    for i, p in enumerate(joint_paths):
        if "/" in p:
            rest[i] = bind[i] @ np.linalg.inv(bind[index[p.rsplit("/", 1)[0]]])
    return rest


def _define_skeleton(stage: Usd.Stage, asset: SkelAsset, a: _Arrays) -> UsdSkel.Skeleton:
    """The Skeleton: joints, bind transforms and rest transforms."""
    skel = UsdSkel.Skeleton.Define(stage, f"{asset.root_path}/{asset.skeleton_name}")
    skel.GetJointsAttr().Set(Vt.TokenArray(a.joint_paths))
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(a.bind))
    if asset.rest_transforms is None:
        rest = _rest_from_bind(a.joint_paths, a.bind)
    else:
        m = len(a.joint_paths)
        rest = np.asarray(asset.rest_transforms, dtype=np.float64).reshape(m, 4, 4)
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(rest))
    return skel


def _define_animation(stage: Usd.Stage, skel: UsdSkel.Skeleton, asset: SkelAsset,
                      a: _Arrays) -> UsdSkel.Animation:
    """The SkelAnimation under the skeleton, one sample per frame, bound as its source."""
    anim = UsdSkel.Animation.Define(stage, f"{asset.root_path}/{asset.skeleton_name}/Anim")
    anim.GetJointsAttr().Set(Vt.TokenArray(a.joint_paths))
    for i, t in enumerate(a.frames):
        if a.local is not None:
            anim.SetTransforms(Vt.Matrix4dArray.FromNumpy(a.local[i]), float(t))
        else:
            anim.GetTranslationsAttr().Set(
                Vt.Vec3fArray.FromNumpy(a.translations[i].astype(np.float32)), float(t)
            )
            anim.GetRotationsAttr().Set(
                Vt.QuatfArray([Gf.Quatf(*map(float, q)) for q in a.rotations[i]]), float(t)
            )
            anim.GetScalesAttr().Set(
                Vt.Vec3hArray([Gf.Vec3h(*map(float, s)) for s in a.scales[i]]), float(t)
            )
    binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
    binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    return anim


def _define_mesh(stage: Usd.Stage, skel: UsdSkel.Skeleton, asset: SkelAsset,
                 a: _Arrays) -> UsdGeom.Mesh:
    """The Mesh (points, faces, extent) bound to the skeleton with its influences."""
    mesh = UsdGeom.Mesh.Define(stage, f"{asset.root_path}/{asset.mesh_name}")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(a.points.astype(np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray(a.counts.tolist()))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray(a.indices.tolist()))
    mesh.GetSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    extent = np.stack([a.points.min(0), a.points.max(0)]).astype(np.float32)
    mesh.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(extent))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(a.constant, a.k).Set(
        Vt.IntArray(a.joint_indices.reshape(-1).tolist())
    )
    binding.CreateJointWeightsPrimvar(a.constant, a.k).Set(
        Vt.FloatArray(a.joint_weights.reshape(-1).tolist())
    )
    G = np.eye(4) if asset.geom_bind_transform is None else np.asarray(
        asset.geom_bind_transform, float)
    binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(G.tolist()))
    if asset.skinning_method != "classicLinear":
        binding.CreateSkinningMethodAttr().Set(asset.skinning_method)
    api = UsdGeom.PrimvarsAPI(mesh.GetPrim())
    for name, values in (asset.primvars or {}).items():
        v = np.asarray(values)
        if v.shape != (len(a.points),):
            raise InputError(f"primvar {name!r} has shape {v.shape}, expected one value per "
                             f"point ({len(a.points)},)")
        integer = np.issubdtype(v.dtype, np.integer)
        pv = api.CreatePrimvar(name, Sdf.ValueTypeNames.IntArray if integer
                               else Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        pv.Set(Vt.IntArray(v.astype(int).tolist()) if integer
               else Vt.FloatArray(v.astype(float).tolist()))
    return mesh
