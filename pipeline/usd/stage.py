"""Stages and their time: opening a USD file, its metadata, the frames to read, and
transforms sampled per frame.

Conventions (of the whole ``pipeline.usd`` package)
---------------------------------------------------
* Matrices follow USD's row-vector convention: a point ``p`` (3,) maps to
  ``[p, 1] @ M`` with ``M`` (4, 4); the translation is in ``M[3, :3]``.  For a
  batch of points ``P`` (n, 3): ``P @ M[:3, :3] + M[3, :3]``.
* Lengths are in stage units (``StageInfo.meters_per_unit`` metres per unit);
  nothing is rescaled here.
* Frames are USD time codes (float64).
* Everything that leaves the package is numpy arrays, plain Python values and its
  dataclasses; pxr's CamelCase stays inside it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
from pxr import Gf, Tf, Usd, UsdGeom

from pipeline.errors import InputError

__all__ = [
    "StageInfo",
    "open_stage",
    "open_source",
    "is_stage",
    "stage_name",
    "stage_info",
    "stage_info_of",
    "check_frames",
    "default_frames",
    "check_finite",
    "matrix",
    "apply_transform",
    "local_to_world_per_frame",
    "local_to_world",
    "world_to_local",
]


@dataclass(frozen=True)
class StageInfo:
    """Stage-level metadata of a USD file.

    Attributes
    ----------
    path : str
        The file (or `stage_name` of a stage opened elsewhere).
    time_codes_per_second : float
    frames_per_second : float
    start, end : float or None
        ``startTimeCode`` / ``endTimeCode``; None when the stage authors no range.
    meters_per_unit : float
    up_axis : str
        ``"Y"`` or ``"Z"``.
    """

    path: str
    time_codes_per_second: float
    frames_per_second: float
    start: float | None
    end: float | None
    meters_per_unit: float
    up_axis: str


def is_stage(obj) -> bool:
    """Whether `obj` is an open ``Usd.Stage`` (for callers that must not import pxr)."""
    return isinstance(obj, Usd.Stage)


def stage_name(stage: Usd.Stage) -> str:
    """What messages call an open stage: its root layer's file (real path), or the
    layer's identifier for an anonymous or in-memory stage (``anon:0x...:tmp.usda``)."""
    root = stage.GetRootLayer()
    return root.realPath or root.identifier


def open_source(source) -> tuple[Usd.Stage, object]:
    """``(stage, name)`` of what a reader is given: a path (opened by `open_stage`; the
    name is the path as given) or an open ``Usd.Stage`` (used as it is, never modified;
    the name is `stage_name`)."""
    if isinstance(source, Usd.Stage):
        return source, stage_name(source)
    return open_stage(source), source


def open_stage(path) -> Usd.Stage:
    """Open a stage read-only, turning every failure into an InputError naming the file.

    An open ``Usd.Stage`` is passed through as it is (the in-process API gives one)."""
    if isinstance(path, Usd.Stage):
        return path
    p = Path(path)
    if not p.exists():
        raise InputError("file not found", path=p)
    if not p.is_file():
        raise InputError("not a file", path=p)
    try:  # USD says only "failed to open layer": ask the OS why first
        os.close(os.open(p, os.O_RDONLY))
    except OSError as exc:
        raise InputError(f"cannot read the file: {exc.strerror or exc}", path=p) from None
    try:
        stage = Usd.Stage.Open(str(p))
    except Tf.ErrorException as exc:
        msg = " ".join(str(exc).split())
        raise InputError(f"cannot be read as USD ({msg})", path=p) from None
    if stage is None:
        raise InputError("cannot be read as USD", path=p)
    return stage


def stage_info_of(stage: Usd.Stage, path) -> StageInfo:
    """`StageInfo` of an open stage read from `path`."""
    has_range = stage.HasAuthoredTimeCodeRange()
    up = str(UsdGeom.GetStageUpAxis(stage))
    return StageInfo(
        path=str(path),
        time_codes_per_second=float(stage.GetTimeCodesPerSecond()),
        frames_per_second=float(stage.GetFramesPerSecond()),
        start=float(stage.GetStartTimeCode()) if has_range else None,
        end=float(stage.GetEndTimeCode()) if has_range else None,
        meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
        up_axis=up,
    )


def stage_info(path) -> StageInfo:
    """Stage metadata of a USD file or an open stage.

    Parameters
    ----------
    path : str, os.PathLike or Usd.Stage
        A file, or an open stage (its `StageInfo.path` is then `stage_name`).

    Returns
    -------
    StageInfo

    Raises
    ------
    InputError
        The file is missing or cannot be read as USD.
    """
    return stage_info_of(*open_source(path))


# --------------------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------------------


def check_frames(frames, path) -> np.ndarray:
    """(F,) float64 time codes, or an InputError naming `path` if empty or not finite."""
    f = np.asarray(frames, dtype=np.float64).reshape(-1)
    if f.size == 0:
        raise InputError("no frames given", path=path)
    if not np.all(np.isfinite(f)):
        raise InputError(f"frames must be finite time codes, got {list(f)}", path=path)
    return f


#: a time code within this fraction of an integer frame (relative to the frame number,
#: at least 1) is that frame when the stage's range is turned into frames
FRAME_SNAP_RTOL = 1e-6


def default_frames(stage: Usd.Stage, sample_times: Iterable[float]) -> np.ndarray:
    """Every integer time code of the stage's range, else the union of samples, else one."""
    if stage.HasAuthoredTimeCodeRange():
        a, b = stage.GetStartTimeCode(), stage.GetEndTimeCode()
        # exporters write frame k at k * (1 + 5e-8) and the like: a range end that is an
        # integer frame but for that rounding is the frame
        lo = math.ceil(a - FRAME_SNAP_RTOL * max(1.0, abs(a)))
        hi = math.floor(b + FRAME_SNAP_RTOL * max(1.0, abs(b)))
        if hi >= lo:
            return np.arange(lo, hi + 1, dtype=np.float64)
        return np.array([float(a)])
    times = sorted({float(t) for t in sample_times})
    if times:
        return np.asarray(times, dtype=np.float64)
    return np.array([float(stage.GetStartTimeCode())])


def check_finite(arr: np.ndarray, frames: np.ndarray, what: str, path, prim: str):
    """InputError naming the first frame and point where `arr` is NaN or inf.

    `arr` is (F, n, 3) per frame (the error names frame and point) or (n, 3)."""
    if arr.size == 0:
        return
    flat = arr.reshape(arr.shape[0], -1)
    # NaN and inf propagate through min / max: a fast pass, the search only on failure.
    if np.isfinite(flat.min(axis=1)).all() and np.isfinite(flat.max(axis=1)).all():
        return
    bad = ~np.isfinite(arr)
    if bad.any():
        if arr.ndim == 3:
            f = int(np.nonzero(bad.any(axis=(1, 2)))[0][0])
            i = int(np.nonzero(bad[f].any(axis=1))[0][0])
            raise InputError(
                f"{what} are not finite (NaN or inf) at frame {frames[f]:g}, point {i}",
                path=path,
                key=prim,
            )
        i = int(np.nonzero(bad.reshape(arr.shape[0], -1).any(axis=1))[0][0])
        raise InputError(f"{what} are not finite (NaN or inf) at point {i}", path=path, key=prim)


# --------------------------------------------------------------------------------------
# Transforms (row-vector convention)
# --------------------------------------------------------------------------------------


def matrix(m: Gf.Matrix4d) -> np.ndarray:
    """(4, 4) float64 array of a Gf.Matrix4d (row-vector convention kept)."""
    return np.array(m, dtype=np.float64).reshape(4, 4)


def apply_transform(P: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Row-vector transform of points P (n, 3) by M (4, 4)."""
    with np.errstate(invalid="ignore", over="ignore"):  # NaN input is reported by the caller
        return P @ M[:3, :3] + M[3, :3]


def local_to_world_per_frame(prim: Usd.Prim, frames: np.ndarray,
                             xf_cache: UsdGeom.XformCache) -> np.ndarray:
    """(F, 4, 4) float64 local-to-world transform of `prim` at each of `frames`."""
    M = np.empty((frames.size, 4, 4), dtype=np.float64)
    for i, t in enumerate(frames):
        xf_cache.SetTime(Usd.TimeCode(float(t)))
        M[i] = matrix(xf_cache.GetLocalToWorldTransform(prim))
    return M


def local_to_world(points_local, mesh_to_world) -> np.ndarray:
    """A mesh's local-space points to world space, frame by frame (the inverse of
    `world_to_local`): ``(F, n, 3)`` points and ``(F, 4, 4)`` row-vector transforms."""
    P = np.asarray(points_local, dtype=np.float64)
    M = np.asarray(mesh_to_world, dtype=np.float64)
    return np.einsum("fni,fij->fnj", P, M[:, :3, :3]) + M[:, None, 3, :3]


def world_to_local(points_world, mesh_to_world) -> np.ndarray:
    """World-space points to a mesh's local space, frame by frame.

    Parameters
    ----------
    points_world : (F, n, 3) float
    mesh_to_world : (F, 4, 4) float
        Row-vector local-to-world per frame (`Character.mesh_to_world`).

    Returns
    -------
    (F, n, 3) float64
    """
    P = np.asarray(points_world, dtype=np.float64)
    M = np.asarray(mesh_to_world, dtype=np.float64)
    if P.ndim != 3 or P.shape[2] != 3 or M.shape != (P.shape[0], 4, 4):
        raise ValueError(
            f"world_to_local: points {P.shape} and transforms {M.shape} must be (F, n, 3) "
            "and (F, 4, 4)"
        )
    Minv = np.linalg.inv(M)
    return np.einsum("fnk,fkl->fnl", P, Minv[:, :3, :3]) + Minv[:, None, 3, :3]
