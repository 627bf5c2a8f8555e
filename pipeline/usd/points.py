"""Points of a point-based prim as the stage composes them, in its LOCAL space."""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from pipeline.errors import InputError

from .stage import check_frames, open_source

__all__ = ["read_local_points", "read_points"]


def read_local_points(attr: Usd.Attribute, frames: np.ndarray, path, prim: str) -> np.ndarray:
    """(F, n, 3) float64 points of `attr` as composed, one Get per frame; an InputError
    names `prim` when there are none or their count changes."""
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


def read_points(path, prim: str, frames) -> np.ndarray:
    """Composed points of a point-based prim in its LOCAL space.

    This is what the stage authors (an augmented layer's points, or a mesh's rest
    points when it is skinned), not what UsdSkel would skin.

    Parameters
    ----------
    path : str, os.PathLike or Usd.Stage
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
    stage, path = open_source(path)
    fr = check_frames(frames, path)
    p = stage.GetPrimAtPath(str(prim)) if Sdf.Path.IsValidPathString(str(prim)) else None
    if not p or not p.IsValid():
        raise InputError("no such prim in the stage", path=path, key=str(prim))
    if not p.IsA(UsdGeom.PointBased):
        raise InputError(
            f"is a {p.GetTypeName() or 'untyped prim'}, not a mesh", path=path, key=str(prim)
        )
    return read_local_points(UsdGeom.PointBased(p).GetPointsAttr(), fr, path, str(prim))
