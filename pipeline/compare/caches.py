"""``secondary compare``: per-frame deviation between two caches, as they render.

Points are compared in world space after UsdSkel skinning where a mesh is still bound,
so an augmented layer can be compared with its input (the deviation is then the
secondary motion) or with another run of the same shot. The caches are compared over
the frames both cover (`pipeline.compare.coverage`); frames only one covers are named,
and fail the comparison unless it was asked to compare the common frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import usd
from ..errors import InputError
from .coverage import Coverage, frame_coverage, frame_runs
from .limits import check_tolerance

__all__ = ["CacheComparison", "compare_caches", "mesh_size"]


def mesh_size(prim: str, A: np.ndarray, rest_a: dict, rest_b: dict) -> float:
    """The size a mesh's deviation is a percentage of ("of size"): the one
    ``secondary run`` measures its secondary motion by (the report's
    ``secondary_displacement``), so that the two agree for an output compared with its
    input: the bounding-box diagonal of the mesh's rest points in world space where
    either cache skins it by UsdSkel (the first's if both), else of its points at the
    first compared frame (a point cache's rest, as the run takes it)."""
    for rest in (rest_a, rest_b):
        if rest.get(prim, 0.0) > 0:
            return float(rest[prim])
    return float(np.linalg.norm(A[0].max(axis=0) - A[0].min(axis=0)))


@dataclass
class CacheComparison:
    """Per mesh and frame: the largest point distance (stage units) between two caches."""

    a: str
    b: str
    frames: np.ndarray
    deviation: dict = field(default_factory=dict)   # prim -> (F,) float
    size: dict = field(default_factory=dict)        # prim -> bounding-box diagonal
    points: dict = field(default_factory=dict)      # prim -> number of points
    coverage: Coverage | None = None                # None: frames given by the caller
    common_frames: bool = False                     # frames only one covers do not fail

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
        if self.coverage is not None:
            out += self.coverage.lines(self.a, self.b)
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

    def failures(self, tolerance: float | None = None) -> list[str]:
        """Why the comparison fails: a deviation above `tolerance` (stage units), or
        frames only one cache covers (unless `common_frames`)."""
        out = []
        cov = self.coverage
        if cov is not None and cov.differs and not self.common_frames:
            only = [f"{name} alone covers frames {frame_runs(f)}"
                    for name, f in ((self.a, cov.only_a), (self.b, cov.only_b)) if f.size]
            out.append("the caches cover different frames: " + "; ".join(only)
                       + f" (compared the {len(self.frames)} frames both cover; "
                       "--common-frames accepts that)")
        if tolerance is not None and not self.max_deviation <= tolerance:
            out.append(f"largest deviation {self.max_deviation:.6g} is above the "
                       f"tolerance {tolerance:g}")
        return out

    def as_dict(self, tolerance: float | None = None) -> dict:
        """Plain data for ``--json``: the per-mesh rows and each mesh's deviation per
        frame (stage units), and the frames only one cache covers."""
        tolerance = check_tolerance(tolerance)
        cov = self.coverage
        only = ((), ()) if cov is None else (cov.only_a, cov.only_b)
        return {"a": self.a, "b": self.b, "frames": [float(f) for f in self.frames],
                "only_in_a": [float(f) for f in only[0]],
                "only_in_b": [float(f) for f in only[1]],
                "common_frames": self.common_frames,
                "tolerance": tolerance, "max_deviation": self.max_deviation,
                "passed": not self.failures(tolerance),
                "prims": [r | {"deviation": [float(x) for x in self.deviation[r["prim"]]]}
                          for r in self.prim_rows()]}


def compare_caches(a, b, prims=None, frames=None,
                   common_frames: bool = False) -> CacheComparison:
    """Compare the meshes two caches have in common (or ``prims``).

    Parameters
    ----------
    a, b : str or os.PathLike
    prims : list of str, optional
    frames : sequence of float, optional
        Compare at these frames; default: the frames both cover (`frame_coverage`),
        the frames only one covers named in the result.
    common_frames : bool
        Frames only one cache covers do not fail the comparison (`failures`).

    Raises
    ------
    InputError
        No frame both cover, no mesh in common, a missing prim or point counts that
        differ.
    """
    coverage = None
    if frames is None:
        coverage = frame_coverage(a, b)
        if coverage.frames.size == 0:
            raise InputError(f"the caches cover no frame in common ({a} covers "
                             f"{frame_runs(usd.covered_frames(a))}, {b} covers "
                             f"{frame_runs(usd.covered_frames(b))})", b)
        frames = coverage.frames
    rest_a, rest_b = {}, {}  # the sizes `secondary run` measures skinned meshes by
    fa, pa = usd.rendered_points(a, frames, rest_sizes=rest_a)
    _, pb = usd.rendered_points(b, fa, rest_sizes=rest_b)
    common = [p for p in pa if p in pb] if prims is None else list(prims)
    for p in common:
        for name, pts in ((a, pa), (b, pb)):
            if p not in pts:
                raise InputError("no such mesh in the cache", name, p)
    if not common:
        raise InputError(f"the caches have no mesh in common (first has {sorted(pa)[:5]}, "
                         f"second {sorted(pb)[:5]})", b)
    res = CacheComparison(str(a), str(b), np.asarray(fa), coverage=coverage,
                          common_frames=bool(common_frames))
    for p in common:
        A, B = pa[p], pb[p]
        if A.shape != B.shape:
            raise InputError(f"point counts differ: {A.shape[1]} against {B.shape[1]}", b, p)
        res.deviation[p] = np.max(np.linalg.norm(A - B, axis=2), axis=1)
        res.size[p] = mesh_size(p, A, rest_a, rest_b)
        res.points[p] = int(A.shape[1])
    return res
