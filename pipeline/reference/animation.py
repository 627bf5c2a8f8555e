"""A reference scene's animation (``*_anim.txt``) as affine transforms of its handles.

Point handles: a translation and Euler angles per handle per frame, about the handle;
bones: Euler angles per bone per frame, posed by forward kinematics down the skeleton.
Both are read in the scene's normalised units (centred on the mesh's bounding box,
divided by its largest coordinate) as the reference implementation reads them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.files.textparse import read_text, to_float
from rigs.handles import euler_about_frame, euler_to_matrix
from rigs.skeleton import bone_forward_kinematics

__all__ = ["point_handle_transforms", "bone_transforms"]


def _anim_tokens(path: Path, count_label: str):
    tokens = read_text(path).split()
    if len(tokens) < 2 or not (tokens[0].isdigit() and tokens[1].isdigit()):
        raise InputError(f"header must be two non-negative integers '{count_label} num_frames'", path=path)
    m, frames = int(tokens[0]), int(tokens[1])
    if frames < 1:
        raise InputError("header says 0 frames", path=path)
    return m, frames, tokens[2:]


def _check_count(values, expected: int, path: Path, detail: str) -> None:
    if len(values) != expected:
        word = "too few" if len(values) < expected else "too many"
        raise InputError(
            f"{word} numbers: {detail} needs {expected} numbers after the header, the file has "
            f"{len(values)}",
            path=path,
        )


def point_handle_transforms(path, C, center, scale) -> np.ndarray:
    """Per-frame affine matrices of point handles (the reference's ``read_pnt_anim``).

    Parameters
    ----------
    path : Path
        The ``*_anim.txt``: ``m frames``, per handle rest translation and Euler angles
        (degrees), then per frame and handle translation and Euler angles.
    C : (m, 3) float
        Normalised handle positions.
    center : (3,) float
    scale : float

    Returns
    -------
    A : (frames, m, 3, 4) float
    """
    path = Path(path)
    m, frames, values = _anim_tokens(path, "num_handles")
    if m != len(C):
        raise InputError(
            f"header says {m} handles but the handle file has {len(C)} point handles", path=path
        )
    _check_count(values, 6 * m + 6 * m * frames, path, f"{m} handles x {frames} frames")
    a = to_float(values, path, "animation")
    rest = a[: 6 * m].reshape(m, 6)
    anim = a[6 * m:].reshape(frames, m, 6)
    deg = math.pi / 180.0
    rest_tran = (rest[:, :3] - center) / scale
    R_rest = euler_to_matrix(rest[:, 3:] * deg)  # (m, 3, 3)
    q = euler_about_frame(anim[..., 3:] * deg, R_rest[None])  # (frames, m, 3, 3)
    q = np.swapaxes(R_rest, -1, -2)[None] @ q
    tran = (anim[..., :3] - center) / scale
    t = tran - rest_tran[None] + C[None] - np.einsum("fmij,mj->fmi", q, C)
    A = np.empty((frames, m, 3, 4))
    A[..., :3] = q
    A[..., 3] = t
    return A


def bone_transforms(path, C, BE, P, center, scale) -> np.ndarray:
    """Per-frame affine matrices of bones (the reference's ``read_bone_anim``).

    Parameters
    ----------
    path : Path
        The ``*_anim.txt``: ``b frames``; root rest translation (3) and Euler angles (3);
        each bone's rest Euler angles (3 each); then per frame the root rotation (3), the
        root translation (3) and each bone's Euler angles (3 each). Angles in degrees.
    C : (nj, 3) float
        Normalised joint positions.
    BE : (b, 2) int
        Bone edges.
    P : (b,) int
        Parent bones (``directed_edge_parents(BE)``).
    center : (3,) float
    scale : float

    Returns
    -------
    A : (frames, b, 3, 4) float
    """
    path = Path(path)
    b, frames, values = _anim_tokens(path, "num_bones")
    if b != len(BE):
        raise InputError(f"header says {b} bones but the handle file has {len(BE)} bone edges", path=path)
    _check_count(values, 6 + 3 * b + frames * (6 + 3 * b), path, f"{b} bones x {frames} frames")
    a = to_float(values, path, "animation")
    deg = math.pi / 180.0
    root_rest_tran = (a[0:3] - center) / scale
    R_root = euler_to_matrix(a[3:6] * deg)
    R_rest = euler_to_matrix(a[6:6 + 3 * b].reshape(b, 3) * deg)  # (b, 3, 3)
    anim = a[6 + 3 * b:].reshape(frames, 6 + 3 * b)
    root_q = euler_about_frame(anim[:, 0:3] * deg, R_root[None])  # (frames, 3, 3)
    root_tran = (anim[:, 3:6] - center) / scale
    q = euler_about_frame(anim[:, 6:].reshape(frames, b, 3) * deg, R_rest[None])  # (frames, b, 3, 3)
    roots = P == -1
    if roots.sum() > 1:  # the reference applies the root rotation only then
        q[:, roots] = q[:, roots] @ root_q[:, None]
    dT = np.zeros((frames, b, 3))
    dT[:, roots] = (root_tran - root_rest_tran)[:, None]
    A = np.empty((frames, b, 3, 4))
    for k in range(frames):
        R, t = bone_forward_kinematics(C, BE, P, q[k], dT[k])
        A[k, :, :, :3] = R
        A[k, :, :, 3] = t
    return A


# --------------------------------------------------------------------------- the reader
