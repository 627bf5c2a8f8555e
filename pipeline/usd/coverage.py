"""Which frames a cache covers, and whether one stage is a layer over another.

A cache covers the integer frames of its time range (``startTimeCode`` to
``endTimeCode``; without a range, the times its points or skeleton animations are
sampled at), less those before the first or after the last time sample of its meshes'
points (where a mesh's points are sampled at two times or more): USD holds the last
sample after it, so such a frame shows a held pose, not a frame of the cache. Used by ``secondary compare`` to
compare two caches over the frames both cover.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pxr import UsdGeom, UsdSkel

from .stage import FRAME_SNAP_RTOL, default_frames, open_stage

__all__ = ["covered_frames", "sample_span", "sublayer_files"]


def sample_span(stage) -> tuple[float, float] | None:
    """(first, last) time sample over the meshes of an open stage whose points are
    sampled at two times or more, or None where none is (the points are static, or a
    single sample holds for every frame). Skeleton animations do not limit it: a pose
    held after the last key is the animation's intent."""
    lo, hi = np.inf, -np.inf
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            times = UsdGeom.Mesh(prim).GetPointsAttr().GetTimeSamples()
            if len(times) >= 2:
                lo, hi = min(lo, times[0]), max(hi, times[-1])
    return None if lo > hi else (float(lo), float(hi))


def covered_frames(path) -> np.ndarray:
    """The frames a cache covers (see the module docstring).

    Parameters
    ----------
    path : str, os.PathLike or Usd.Stage

    Returns
    -------
    (F,) float64
        Time codes, increasing; empty when the range and the samples do not meet.
    """
    stage = open_stage(path)
    if not stage.HasAuthoredTimeCodeRange():
        return default_frames(stage, _samples(stage))
    frames = default_frames(stage, [])
    span = sample_span(stage)
    if span is not None:
        lo, hi = span
        keep = ((frames >= lo - FRAME_SNAP_RTOL * max(1.0, abs(lo)))
                & (frames <= hi + FRAME_SNAP_RTOL * max(1.0, abs(hi))))
        frames = frames[keep]
    return frames


def _samples(stage) -> list[float]:
    """Every time sample of the meshes' points and the skeleton animations, sorted."""
    out = set()
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            out.update(UsdGeom.Mesh(prim).GetPointsAttr().GetTimeSamples())
        elif prim.IsA(UsdSkel.Animation):
            for attr in prim.GetAttributes():
                out.update(attr.GetTimeSamples())
    return sorted(float(t) for t in out)


def sublayer_files(path) -> list[Path]:
    """The files a stage's root layer sublayers directly, resolved (real paths); empty for
    a stage without sublayers or one not on disk."""
    stage = open_stage(path)
    root = stage.GetRootLayer()
    out = []
    for sub in root.subLayerPaths:
        resolved = root.ComputeAbsolutePath(sub)
        if resolved:
            out.append(Path(os.path.realpath(resolved)))
    return out
