"""A skinned box for the paint-map, region and dial tests: 2 m along x, two joints
(``root`` at x = -1 and ``root/tip`` at x = 0) whose weights blend over x in
[-0.3, 0.3]; the root bounces and the tip swings, so the box jiggles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from pipeline.usd import JointAnimation, SkelAsset, write_skel_asset
from tests.pipeline.usd.helpers import rot_z, translate

BOX_PRIM = "/Root/Body"
LENGTH = 2.0


def box_points():
    """Points and triangles of the box surface (edges of at most 0.25 m)."""
    box = trimesh.creation.box(extents=(LENGTH, 0.5, 0.5))
    v, f = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.25)
    return np.asarray(v, float), np.asarray(f, np.int64)


def box_asset(frames: int = 24, primvars=None) -> SkelAsset:
    P, F = box_points()
    x = P[:, 0]
    s = np.clip((x + 0.3) / 0.6, 0.0, 1.0)
    w_tip = s * s * (3 - 2 * s)
    idx = np.tile([0, 1], (len(P), 1))
    wts = np.stack([1 - w_tip, w_tip], axis=1)
    bind = np.stack([translate(-1.0, 0, 0), translate(0.0, 0, 0)])
    t = np.arange(frames) / 24.0
    local = np.zeros((frames, 2, 4, 4))
    for i, ti in enumerate(t):
        bounce = 0.25 * np.sin(2 * np.pi * 1.5 * ti) * min(1.0, 4 * ti)
        local[i, 0] = translate(-1.0, bounce, 0)
        local[i, 1] = rot_z(0.5 * np.sin(2 * np.pi * ti)) @ translate(1.0, 0, 0)
    return SkelAsset(
        points=P, face_vertex_counts=np.full(len(F), 3), face_vertex_indices=F.ravel(),
        joints=["root", "root/tip"], bind_transforms=bind, joint_indices=idx,
        joint_weights=wts, animation=JointAnimation(local_transforms=local,
                                                    frames=list(range(1, frames + 1))),
        primvars=primvars)


def write_box(path: Path, primvars=None, frames: int = 24) -> Path:
    write_skel_asset(path, box_asset(frames, primvars))
    return Path(path)
