"""Tet meshes stored in a stage: the vertices and tetrahedra of a UsdGeom.TetMesh prim."""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from pipeline.errors import InputError

from .stage import apply_transform, check_finite, matrix, open_source

__all__ = ["read_tet_mesh_prim"]


def read_tet_mesh_prim(path, prim: str, frame: float | None = None, world: bool = True):
    """Vertices and tetrahedra of a UsdGeom.TetMesh prim.

    Parameters
    ----------
    path : str, os.PathLike or Usd.Stage
        A USD file or an open stage.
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
    stage, path = open_source(path)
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
        M = matrix(UsdGeom.Xformable(p).ComputeLocalToWorldTransform(Usd.TimeCode(t)))
        X = apply_transform(X, M)
    check_finite(X, np.array([t]), "TetMesh points", path, sp)
    return X, T
