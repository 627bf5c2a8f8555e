"""The augmented layer: new points of some meshes as an ``over`` layer on the input.

`augmented_layer` builds it from an open stage as an anonymous layer with no sublayer
(what the in-process API returns); `write_over_input` writes such a layer to a file
that sublayers the input (or flattened); `write_augmented_layer` does both from paths.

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

import math
from dataclasses import dataclass
import os
from pathlib import Path
from typing import Mapping

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

from pipeline.errors import InputError

from .bounds import skel_root_extents
from .output import file_format, layer_data_value, same_file, write_layer_atomically
from .skel import under_skel_root
from .stage import check_finite, check_frames, open_stage, stage_name

__all__ = ["STALE_ATTRIBUTES", "augmented_layer", "write_augmented_layer", "write_over_input"]

#: Attributes on an overridden mesh that describe the primary motion and would be
#: stale next to the new points; `write_augmented_layer` blocks them where authored.
STALE_ATTRIBUTES = ("normals", "primvars:normals", "velocities", "accelerations")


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


def write_augmented_layer(
    out_path,
    input_path,
    overrides: Mapping[str, np.ndarray],
    frames,
    time_codes_per_second: float | None = None,
    custom_data: Mapping | None = None,
    flatten: bool = False,
    block_stale: bool = True,
    publish_to=None,
) -> Path:
    """Write the augmented points of some meshes as a USD layer over the input.

    The layer sublayers the input (a relative path where possible) and holds only
    ``over`` specs: per frame ``points`` and ``extent`` of each overridden mesh.
    For a mesh under a SkelRoot it also authors an empty ``skel:skeleton``
    relationship, which binds it to no skeleton, so that UsdSkel and Hydra stop
    skinning it and the baked points render (see the module docstring), and the
    SkelRoot's ``extent`` per frame (UsdSkel would bound it by its joints alone:
    :mod:`pipeline.usd.bounds`).  Where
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
    publish_to : callable, optional
        ``publish_to(tmp, out)`` takes the finished temporary file over instead of the
        rename (see `pipeline.usd.output.write_layer_atomically`).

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
    file_format(out)
    stage = open_stage(inp)
    _refuse_overwriting_input(out, inp)
    layer = augmented_layer(stage, overrides, frames,
                            time_codes_per_second=time_codes_per_second,
                            custom_data=custom_data, block_stale=block_stale, where=out,
                            tag=out.suffix.lower())
    return write_over_input(layer, out, inp, flatten=flatten, publish_to=publish_to)


def _refuse_overwriting_input(out: Path, inp: Path) -> None:
    if same_file(out, inp):
        raise InputError(
            "the output would overwrite the input; choose another output path", path=out
        )


def augmented_layer(
    stage: Usd.Stage,
    overrides: Mapping[str, np.ndarray],
    frames,
    *,
    time_codes_per_second: float | None = None,
    custom_data: Mapping | None = None,
    block_stale: bool = True,
    where=None,
    tag: str = ".usda",
    time_range=None,
) -> Sdf.Layer:
    """The augmented points of some meshes as an anonymous layer of ``over`` specs.

    What `write_augmented_layer` writes, before it sublayers the input: the same
    specs, the same stage metadata copied from `stage`, and no sublayer. The stage is
    read, never modified. To see the result, the layer must be stronger than the
    stage's own layers (``docs/api.md``: the strongest sublayer of the session layer, or
    a new root layer that sublayers it and the original root).

    Parameters
    ----------
    stage : Usd.Stage
        The input stage; messages about its prims name it by its file, or by its root
        layer's identifier when it has none (`stage_name`).
    overrides, frames, time_codes_per_second, custom_data, block_stale
        As for `write_augmented_layer`.
    where : str or os.PathLike, optional
        What messages about the overrides themselves (shapes, NaN, repeated frames)
        name: the output file when there is one; default the stage.
    tag : str
        The anonymous layer's extension (``.usda``, ``.usdc``): its file format.
    time_range : (first, last), optional
        The layer's ``startTimeCode`` and ``endTimeCode``; default the stage's authored
        range, else the frames'.

    Returns
    -------
    Sdf.Layer
        Anonymous; it lives as long as a Python reference to it (or a stage using it).

    Raises
    ------
    InputError
        A prim that is missing or not a Mesh, arrays of the wrong shape or with NaN/inf,
        repeated frames, a conflicting time_codes_per_second, no overrides.
    """
    inp = stage_name(stage)
    out = inp if where is None else where
    fr, in_tcps = _checked_request(stage, overrides, frames, time_codes_per_second, inp, out)
    # everything is validated before anything is written
    plan = [_mesh_override(stage, str(p), pts, fr, inp, out, block_stale)
            for p, pts in overrides.items()]
    # UsdSkel would bound a SkelRoot by its joints alone once skinning is off
    root_extents = skel_root_extents(stage, {m.path: m.points for m in plan if m.skinned}, fr)
    layer = _new_layer(stage, fr, in_tcps, custom_data, tag, time_range)
    with Sdf.ChangeBlock():
        for m in plan:
            _author_mesh(layer, m, fr)
        for path, ext in root_extents.items():
            _author_extents(layer, path, ext, fr)
    return layer


@dataclass
class _MeshOverride:
    """One mesh's validated override: its points per frame and how to author them."""

    path: str
    points: np.ndarray      # (F, n, 3) float32 or float64
    type_name: object       # the points attribute's Sdf value type
    double: bool            # authored as double precision
    skinned: bool           # under a SkelRoot: its skinning is switched off
    stale: list             # (name, type) of authored attributes the points make stale


def _checked_request(stage, overrides, frames, time_codes_per_second, inp, out):
    """The frames (validated, distinct) and the input's time codes per second."""
    fr = check_frames(frames, inp)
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
    return fr, in_tcps


def _mesh_override(stage, sp: str, pts, fr, inp, out, block_stale: bool) -> _MeshOverride:
    """Check one mesh's override points against its prim (a Mesh with that many points,
    finite values within the points' precision)."""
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
        check_finite(arr, fr, "override points", out, sp)  # raises, naming the frame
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
    return _MeshOverride(sp, arr, type_name, double, under_skel_root(prim), stale)


def _new_layer(stage, fr, in_tcps: float, custom_data, tag: str, time_range) -> Sdf.Layer:
    """An empty anonymous layer with the stage's metadata: time codes per second and
    frames per second, units, up axis, default prim; its time range ``time_range``, else
    the stage's authored one, else the frames'."""
    layer = Sdf.Layer.CreateAnonymous("secondary" + tag)
    root = stage.GetRootLayer()
    layer.timeCodesPerSecond = in_tcps
    layer.framesPerSecond = float(stage.GetFramesPerSecond())
    if time_range is not None:
        layer.startTimeCode, layer.endTimeCode = (float(t) for t in time_range)
    elif stage.HasAuthoredTimeCodeRange():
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
        layer.customLayerData = {str(k): layer_data_value(v) for k, v in custom_data.items()}
    return layer


def _author_mesh(layer: Sdf.Layer, m: _MeshOverride, fr) -> None:
    """``over`` specs down to the mesh: its points and extent per frame, its skinning
    switched off (under a SkelRoot) and its stale attributes blocked."""
    spec = Sdf.CreatePrimInLayer(layer, m.path)
    pts_spec = Sdf.AttributeSpec(spec, UsdGeom.Tokens.points, m.type_name)
    ext_spec = Sdf.AttributeSpec(spec, UsdGeom.Tokens.extent, Sdf.ValueTypeNames.Float3Array)
    if m.skinned:
        rel = Sdf.RelationshipSpec(spec, "skel:skeleton", custom=False)
        rel.targetPathList.ClearEditsAndMakeExplicit()
    for name, tn in m.stale:
        a = Sdf.AttributeSpec(spec, name, tn)
        a.default = Sdf.ValueBlock()
    pp, ep = pts_spec.path, ext_spec.path
    # FromNumpy converts float64 to float32 itself
    make = Vt.Vec3dArray.FromNumpy if m.double else Vt.Vec3fArray.FromNumpy
    extent = UsdGeom.PointBased.ComputeExtent
    for i, t in enumerate(fr):
        v = make(m.points[i])
        layer.SetTimeSample(pp, float(t), v)
        layer.SetTimeSample(ep, float(t), extent(v))


def _author_extents(layer: Sdf.Layer, path: str, ext: np.ndarray, fr) -> None:
    """A SkelRoot's extent per frame (``ext`` (F, 2, 3))."""
    spec = Sdf.CreatePrimInLayer(layer, path)
    ep = Sdf.AttributeSpec(spec, UsdGeom.Tokens.extent, Sdf.ValueTypeNames.Float3Array).path
    for i, t in enumerate(fr):
        layer.SetTimeSample(ep, float(t), Vt.Vec3fArray.FromNumpy(ext[i].astype(np.float32)))


def write_over_input(layer: Sdf.Layer, out_path, input_path, flatten: bool = False,
                     publish_to=None) -> Path:
    """Write an `augmented_layer` to `out_path` as a layer over the input file.

    The written layer sublayers the input by a relative path where possible; with
    `flatten`, the composed stage is flattened into a standalone file instead (keeping
    the layer's customLayerData). Written to a temporary file and renamed (or handed to
    ``publish_to``: see `write_augmented_layer`); `layer` is as it was afterwards (the
    sublayer is added for the write only).

    Raises
    ------
    InputError
        An unsupported extension, an output equal to the input, a write that fails.
    """
    out = Path(out_path)
    inp = Path(input_path)
    fmt = file_format(out)
    _refuse_overwriting_input(out, inp)
    # the sublayer is added for the write and taken off again after it
    sub = str(inp.resolve()) if flatten else \
        _relative_asset_path(inp.resolve(), out.resolve().parent)
    layer.subLayerPaths.append(sub)
    try:
        if flatten:
            flat = Usd.Stage.Open(layer).Flatten()
            if layer.customLayerData:
                flat.customLayerData = layer.customLayerData
            write_layer_atomically(flat, out, fmt, publish_to)
        else:
            write_layer_atomically(layer, out, fmt, publish_to)
    finally:
        del layer.subLayerPaths[len(layer.subLayerPaths) - 1]
    return out
