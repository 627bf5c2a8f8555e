"""``secondary compare``: per-frame deviation between two caches, as they render.

Points are compared in world space after UsdSkel skinning where a mesh is still bound,
so an augmented layer can be compared with its input (the deviation is then the
secondary motion) or with another run of the same shot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import usd
from ..errors import InputError

__all__ = ["CacheComparison", "compare_caches"]


@dataclass
class CacheComparison:
    """Per mesh and frame: the largest point distance (stage units) between two caches."""

    a: str
    b: str
    frames: np.ndarray
    deviation: dict = field(default_factory=dict)   # prim -> (F,) float
    size: dict = field(default_factory=dict)        # prim -> bounding-box diagonal
    points: dict = field(default_factory=dict)      # prim -> number of points

    @property
    def max_deviation(self) -> float:
        return max((float(d.max()) for d in self.deviation.values()), default=0.0)

    def prim_rows(self) -> list[dict]:
        """One row per mesh: its largest deviation and where, relative to its size, and
        the mean and root-mean-square over the frames (stage units)."""
        rows = []
        for prim, d in self.deviation.items():
            k = int(np.argmax(d))
            rows.append({"prim": prim, "max": float(d[k]), "frame": float(self.frames[k]),
                         "relative": float(d[k] / max(self.size[prim], 1e-300)),
                         "mean": float(d.mean()), "rms": float(np.sqrt(np.mean(d * d))),
                         "size": float(self.size[prim]), "points": int(self.points[prim])})
        return rows

    def lines(self) -> list[str]:
        """The table ``secondary compare`` prints: one row per mesh."""
        out = [f"comparing {self.a} with {self.b}: {len(self.frames)} frames "
               f"[{self.frames[0]:g}, {self.frames[-1]:g}]"]
        rows = self.prim_rows()
        width = max([len("prim")] + [len(r["prim"]) for r in rows])
        out.append(f"  {'prim':<{width}}  {'points':>7}  {'max':>11}  {'frame':>7}  "
                   f"{'of size':>8}  {'mean':>11}  {'rms':>11}")
        for r in rows:
            out.append(f"  {r['prim']:<{width}}  {r['points']:>7}  {r['max']:>11.6g}  "
                       f"{r['frame']:>7g}  {r['relative']:>8.3%}  {r['mean']:>11.6g}  "
                       f"{r['rms']:>11.6g}")
        out.append(f"largest deviation {self.max_deviation:.6g}")
        return out

    def as_dict(self, tolerance: float | None = None) -> dict:
        """Plain data for ``--json``: the per-mesh rows and each mesh's deviation per
        frame (stage units)."""
        return {"a": self.a, "b": self.b, "frames": [float(f) for f in self.frames],
                "tolerance": tolerance, "max_deviation": self.max_deviation,
                "passed": tolerance is None or self.max_deviation <= tolerance,
                "prims": [r | {"deviation": [float(x) for x in self.deviation[r["prim"]]]}
                          for r in self.prim_rows()]}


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
        res.points[p] = int(A.shape[1])
    return res
