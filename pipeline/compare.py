"""``secondary compare``: per-frame deviation between two caches, as they render.

Points are compared in world space after UsdSkel skinning where a mesh is still bound,
so an augmented layer can be compared with its input (the deviation is then the
secondary motion) or with another run of the same shot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import usd
from .errors import InputError

__all__ = ["CacheComparison", "compare_caches"]


@dataclass
class CacheComparison:
    """Per mesh and frame: the largest point distance (stage units) between two caches."""

    a: str
    b: str
    frames: np.ndarray
    deviation: dict = field(default_factory=dict)   # prim -> (F,) float
    size: dict = field(default_factory=dict)        # prim -> bounding-box diagonal

    @property
    def max_deviation(self) -> float:
        return max((float(d.max()) for d in self.deviation.values()), default=0.0)

    def lines(self) -> list[str]:
        out = [f"comparing {self.a} with {self.b}: {len(self.frames)} frames "
               f"[{self.frames[0]:g}, {self.frames[-1]:g}]"]
        for prim, d in self.deviation.items():
            k = int(np.argmax(d))
            out.append(f"  {prim}: max {d[k]:.6g} at frame {self.frames[k]:g} "
                       f"({d[k] / max(self.size[prim], 1e-300):.3%} of its size), "
                       f"mean {d.mean():.6g}")
        out.append(f"largest deviation {self.max_deviation:.6g}")
        return out


def compare_caches(a, b, prims=None, frames=None) -> CacheComparison:
    """Compare the meshes two caches have in common (or ``prims``) over common frames."""
    fa, pa = usd.rendered_points(a, frames)
    fb, pb = usd.rendered_points(b, frames if frames is not None else fa)
    common = [p for p in pa if p in pb] if prims is None else list(prims)
    for p in common:
        for name, pts in ((a, pa), (b, pb)):
            if p not in pts:
                raise InputError("no such mesh in the cache", name, p)
    if not common:
        raise InputError(f"the caches have no mesh in common (first has {sorted(pa)[:5]}, "
                         f"second {sorted(pb)[:5]})", b)
    res = CacheComparison(str(a), str(b), np.asarray(fa))
    for p in common:
        A, B = pa[p], pb[p]
        if A.shape != B.shape:
            raise InputError(f"point counts differ: {A.shape[1]} against {B.shape[1]}", b, p)
        res.deviation[p] = np.max(np.linalg.norm(A - B, axis=2), axis=1)
        res.size[p] = float(np.linalg.norm(A[0].max(axis=0) - A[0].min(axis=0)))
    return res
