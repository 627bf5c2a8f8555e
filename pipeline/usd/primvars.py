"""Per-point primvars of a mesh: the paint maps (``primvars:secondary:stiffness``,
``primvars:secondary:mask``) and region ids, read as one float per point.

Interpolation ``vertex`` and ``varying`` give a value per point; ``constant`` one for all;
``faceVarying`` (a value per face corner) and ``uniform`` (per face) are averaged onto
each point over the corners or faces that touch it. Indexed primvars are flattened.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, UsdGeom

from pipeline.errors import InputError

from .stage import open_stage

__all__ = ["read_point_primvars"]

_SCALAR_TYPES = {Sdf.ValueTypeNames.FloatArray, Sdf.ValueTypeNames.DoubleArray,
                 Sdf.ValueTypeNames.HalfArray, Sdf.ValueTypeNames.IntArray,
                 Sdf.ValueTypeNames.Int64Array, Sdf.ValueTypeNames.UIntArray,
                 Sdf.ValueTypeNames.BoolArray, Sdf.ValueTypeNames.Float,
                 Sdf.ValueTypeNames.Double, Sdf.ValueTypeNames.Half, Sdf.ValueTypeNames.Int,
                 Sdf.ValueTypeNames.Bool}


def read_point_primvars(source, prim: str, names, frame: float, ids=()) -> dict:
    """One float per point of the mesh ``prim`` for each primvar in ``names``.

    Parameters
    ----------
    source : path or Usd.Stage
    prim : str
        Mesh prim path.
    names : iterable of str
        Primvar names without the ``primvars:`` namespace (``"secondary:stiffness"``).
    frame : float
        Time code the values are read at (the rest frame).
    ids : collection of str
        The names among ``names`` that hold region ids: from ``faceVarying`` and
        ``uniform`` values each point takes the id most of its corners or faces carry
        (the lowest on a tie), never an average of ids.

    Returns
    -------
    dict of str to (n,) float64 or None
        None where the mesh has no such primvar (or it has no value).

    Raises
    ------
    InputError
        A primvar that is not one number per element, has the wrong count for its
        interpolation, or holds NaN/inf (naming the prim and the primvar).
    """
    stage = open_stage(source)
    p = stage.GetPrimAtPath(prim)
    where = stage.GetRootLayer().identifier
    if not p or not p.IsA(UsdGeom.Mesh):
        raise InputError("no such Mesh prim to read paint maps from", where, prim)
    mesh = UsdGeom.Mesh(p)
    pts = mesh.GetPointsAttr().Get(frame)
    n = 0 if pts is None else len(pts)
    api = UsdGeom.PrimvarsAPI(p)
    out = {}
    for name in names:
        pv = api.GetPrimvar(name)
        key = f"{prim}: primvars:{name}"
        if not pv or not pv.HasValue():
            out[name] = None
            continue
        if pv.GetTypeName() not in _SCALAR_TYPES:
            raise InputError(f"is of type {pv.GetTypeName()}: a paint map or region id is one "
                             "number per point (float[] or int[])", where, key)
        value = pv.ComputeFlattened(frame)
        a = np.atleast_1d(np.asarray(value, dtype=np.float64))
        interp = pv.GetInterpolation()
        try:
            out[name] = _per_point(a, interp, mesh, n, frame, categorical=name in ids)
        except ValueError as err:
            raise InputError(str(err), where, key) from None
        if not np.all(np.isfinite(out[name])):
            raise InputError("has NaN or infinite values", where, key)
    return out


def _per_point(a: np.ndarray, interp: str, mesh, n: int, frame: float,
               categorical: bool = False) -> np.ndarray:
    if interp == UsdGeom.Tokens.constant:
        if a.size != 1:
            raise ValueError(f"constant interpolation with {a.size} values (expected 1)")
        return np.full(n, a[0])
    if interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        if a.size != n:
            raise ValueError(f"has {a.size} values for the mesh's {n} points "
                             f"({interp} interpolation)")
        return a
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(frame), dtype=np.int64)
    idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(frame), dtype=np.int64)
    if interp == UsdGeom.Tokens.faceVarying:
        if a.size != idx.size:
            raise ValueError(f"has {a.size} values for the mesh's {idx.size} face corners "
                             "(faceVarying interpolation)")
        corner_values, corner_points = a, idx
    elif interp == UsdGeom.Tokens.uniform:
        if a.size != counts.size:
            raise ValueError(f"has {a.size} values for the mesh's {counts.size} faces "
                             "(uniform interpolation)")
        corner_values, corner_points = np.repeat(a, counts), idx
    else:
        raise ValueError(f"has interpolation {interp!r}: use vertex, varying, constant, "
                         "faceVarying or uniform")
    hits = np.bincount(corner_points, minlength=n)
    if np.any(hits == 0):
        raise ValueError(f"{int(np.sum(hits == 0))} points are on no face, so a "
                         f"{interp} value does not reach them: use vertex interpolation")
    if categorical:
        return _majority(corner_points, corner_values, n)
    total = np.bincount(corner_points, weights=corner_values, minlength=n)
    return total / hits


def _majority(points: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Per point, the value most of its corners carry (the lowest on a tie)."""
    pairs, counts = np.unique(np.stack([points.astype(np.float64), values]), axis=1,
                              return_counts=True)
    order = np.lexsort((pairs[1], -counts, pairs[0]))  # by point, most first, lowest id
    p = pairs[0, order].astype(np.int64)
    first = np.ones(len(p), dtype=bool)
    first[1:] = p[1:] != p[:-1]
    out = np.empty(n)
    out[p[first]] = pairs[1, order][first]
    return out
