"""`Character`: one skinned or point-cached mesh as read from a USD stage (plain arrays)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Character", "extent_diagonal"]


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
    skinning_off : bool
        A point cache whose mesh has skinning weights and an explicitly empty
        ``skel:skeleton``: skinning switched off, as an augmented layer does (the points
        are an earlier result's).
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
    skinning_off: bool = False

    @property
    def n_points(self) -> int:
        return int(self.rest_points.shape[0])

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])


def extent_diagonal(P: np.ndarray) -> float:
    """Length of the bounding-box diagonal of points P (n, 3); 0 for no points."""
    if P.shape[0] == 0:
        return 0.0
    return float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))
