"""Small caches for the preview tests, written with the pipeline's own USD writers."""

from __future__ import annotations

import numpy as np
import trimesh


def sphere(subdivisions: int = 3):
    """(points (n, 3), faces (f, 3)) of a unit icosphere."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(m.vertices), np.asarray(m.faces)


def write_cache(path, points, faces, frames=None, prim="/Test/Mesh", up_axis="Y",
                meters_per_unit=1.0):
    """A point cache through `pipeline.usd.write_mesh_cache`; points (F, n, 3) or (n, 3)
    (static over `frames`, default 1..F)."""
    from pipeline import usd

    P = np.asarray(points, dtype=float)
    if frames is None:
        frames = np.arange(1, (P.shape[0] if P.ndim == 3 else 1) + 1, dtype=float)
    frames = np.asarray(frames, dtype=float)
    if P.ndim == 2:
        P = np.repeat(P[None], frames.size, axis=0)
    usd.write_mesh_cache(path, prim, P, faces, frames, up_axis=up_axis,
                         meters_per_unit=meters_per_unit)
    return path


def write_layer(path, input_path, prim, points, frames):
    """An augmented layer over `input_path` (customLayerData secondary:input), through
    `pipeline.usd.write_augmented_layer`; points (F, n, 3) local = world here."""
    from pipeline import usd

    usd.write_augmented_layer(path, input_path, {prim: np.asarray(points, dtype=float)},
                              frames, custom_data={"secondary:input": str(input_path)})
    return path
