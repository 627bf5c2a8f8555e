"""Standalone mesh caches: one Mesh with time-sampled points, written without an input
stage (for results that have none, such as the reference scenes)."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
from pxr import Sdf, UsdGeom, Vt

from pipeline.errors import InputError

from .output import file_format, layer_data_value, write_layer_atomically
from .stage import check_finite, check_frames

__all__ = ["write_mesh_cache", "valid_prim_name"]


def valid_prim_name(name: str) -> str:
    """``name`` made a valid USD prim name: each character that is not a letter, digit
    or underscore becomes ``_``, and a name that starts with a digit gets a leading
    ``_`` (``"sphere.v2"`` -> ``"sphere_v2"``, ``"01_sphere"`` -> ``"_01_sphere"``,
    ``"sphere copy"`` -> ``"sphere_copy"``, ``""`` -> ``"_"``)."""
    out = "".join(c if c.isascii() and (c.isalnum() or c == "_") else "_" for c in name)
    if not out or out[0].isdigit():
        out = "_" + out
    if not Sdf.Path.IsValidIdentifier(out):  # cannot happen; USD's own check decides
        raise ValueError(f"cannot make a prim name of {name!r}")
    return out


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
    publish_to=None,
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
    publish_to : callable, optional
        ``publish_to(tmp, out)`` takes the finished temporary file over instead of the
        rename (see `pipeline.usd.output.write_layer_atomically`).

    Returns
    -------
    Path
    """
    out = Path(out_path)
    fmt = file_format(out)
    fr = check_frames(frames, out)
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
    check_finite(P, fr, "points", out, sp)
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
        layer.customLayerData = {str(k): layer_data_value(v) for k, v in custom_data.items()}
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
    write_layer_atomically(layer, out, fmt, publish_to)
    return out
