"""The heat map of the secondary displacement: which points to compare, their distances,
the scale and the colours.

Per point, the heat is the distance between the cache and its input (or the cache drawn
beside it), over the prims both have (`heat_pairs`, `point_distances`). The scale runs
from 0 to a round number above the largest distance of the shot (`nice_ceiling`), the
same on every frame. The colours go from a muted blue (no secondary motion: the lighting
still reads) through green and amber to red at the top of the scale (`heat_colours`,
`HEAT_SRGB`; the colour bar is drawn by `pipeline.preview.overlay.heat_bar`).
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.errors import InputError

from .raster import srgb_to_linear

__all__ = ["HEAT_STOPS", "HEAT_SRGB", "NICE", "heat_pairs", "point_distances",
           "heat_colours", "nice_ceiling"]

#: The heat map's colours (sRGB) at evenly spaced values from 0 to 1.
HEAT_STOPS = np.array([
    [0.50, 0.58, 0.70],
    [0.45, 0.70, 0.72],
    [0.72, 0.84, 0.45],
    [0.98, 0.80, 0.30],
    [0.95, 0.48, 0.20],
    [0.82, 0.14, 0.12],
])


def _heat_table(n: int = 256) -> np.ndarray:
    x = np.linspace(0.0, 1.0, n)
    k = HEAT_STOPS.shape[0] - 1
    pos = x * k
    i = np.minimum(pos.astype(int), k - 1)
    f = (pos - i)[:, None]
    return (1 - f) * HEAT_STOPS[i] + f * HEAT_STOPS[i + 1]


#: (256, 3) float64: the heat map's sRGB colours (0..1) from 0 to the top of the scale.
HEAT_SRGB = _heat_table()
_HEAT_LINEAR = srgb_to_linear(HEAT_SRGB).astype(np.float32)


def heat_pairs(main, src) -> list:
    """(index in main's points, index in src's points) slices of the prims they share.

    main, src : `pipeline.preview.chunks.Source`. InputError when a shared prim has a
    different point count in each, or when they share no prim."""
    pairs = []
    for i, p in enumerate(main.cache.prims):
        if p not in src.cache.prims:
            continue
        j = src.cache.prims.index(p)
        if main.cache.n_points[i] != src.cache.n_points[j]:
            raise InputError(f"has {main.cache.n_points[i]} points in {main.cache.path} but "
                             f"{src.cache.n_points[j]} in {src.cache.path}: the heat map needs "
                             "the same mesh", path=src.cache.path, key=p)
        pairs.append((slice(main.offsets[i], main.offsets[i + 1]),
                      slice(src.offsets[j], src.offsets[j + 1])))
    if not pairs:
        raise InputError(f"shares no mesh with {main.cache.path}: the heat map compares the "
                         "same prims", path=src.cache.path)
    return pairs


def point_distances(P, Q, pairs) -> np.ndarray:
    """(F, n) distance per point between P (F, n, 3) and the matching points of Q
    (F, m, 3), by `heat_pairs`; 0 on points of prims Q does not have."""
    out = np.zeros(P.shape[:2])
    for a, b in pairs:
        out[:, a] = np.linalg.norm(P[:, a] - Q[:, b], axis=2)
    return out


def heat_colours(values, vmax: float, linear: bool = True) -> np.ndarray:
    """(n, 3) float32 colours of values (n,) on the heat map from 0 to `vmax`.

    linear: linear RGB (for the rasteriser), else sRGB in 0..1."""
    v = np.asarray(values, dtype=np.float64)
    t = np.clip(v / vmax, 0.0, 1.0) if vmax > 0 else np.zeros_like(v)
    idx = np.round(t * (HEAT_SRGB.shape[0] - 1)).astype(np.int64)
    return (_HEAT_LINEAR if linear else HEAT_SRGB.astype(np.float32))[idx]


#: Mantissas of the round numbers a heat scale ends at.
NICE = (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)


def nice_ceiling(x: float) -> float:
    """The smallest round number (`NICE` times a power of ten) that is >= x (> 0)."""
    if not x > 0:
        return 1.0
    e = math.floor(math.log10(x))
    for m in NICE:
        if m * 10.0 ** e >= x * (1 - 1e-9):
            return float(f"{m * 10.0 ** e:.12g}")  # 0.3, not 0.30000000000000004
    return 10.0 ** (e + 1)
