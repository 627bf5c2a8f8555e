"""Faces of a UsdGeom.Mesh: its validated polygon topology and a right-handed fan
triangulation of it."""

from __future__ import annotations

import numpy as np
from pxr import UsdGeom

from pipeline.errors import InputError

__all__ = ["mesh_topology", "triangulate", "orientation_flip"]


def mesh_topology(mesh: UsdGeom.Mesh, n: int, path, frame: float):
    """``faceVertexCounts`` (p,) and ``faceVertexIndices`` (q,) int64 of `mesh` at
    `frame`, checked against its point count `n`; an InputError names the prim."""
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


def triangulate(counts: np.ndarray, indices: np.ndarray, flip: bool) -> np.ndarray:
    """Fan triangulation (f, 3) of polygons given as counts / flat indices."""
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    ntri = np.maximum(counts - 2, 0)
    poly = np.repeat(np.arange(counts.size), ntri)
    k = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    s = starts[poly]
    a, b, c = indices[s], indices[s + k + 1], indices[s + k + 2]
    tri = np.stack([a, c, b] if flip else [a, b, c], axis=1)
    return tri.astype(np.int64, copy=False)


def orientation_flip(mesh: UsdGeom.Mesh, linear: np.ndarray) -> bool:
    """Whether triangles must be reversed to be right-handed in world space, given the
    mesh's ``orientation`` and its local-to-world `linear` (4, 4)."""
    left = mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
    mirrored = float(np.linalg.det(linear[:3, :3])) < 0.0
    return bool(left) != mirrored
