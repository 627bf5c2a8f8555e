"""The measures of ``secondary bench``: error against the reference, and frame times.

On the render vertices, over the whole shot,

    err = sqrt(sum_f |u_c,f - u_c,f^ref|^2 / sum_f |u_c,f^ref|^2)

(plain relative L2, the measure the Fast CD paper's figures use), the same over the
first :data:`EARLY_FRAMES` frames, the same over the first ``f`` frames at
:data:`GROWTH_POINTS` evenly spaced ``f`` (how the error grows over the shot), and
``max_deviation_over_size``: the largest ``|u_c - u_c^ref|`` of any render vertex in any
frame over the body's size (the render surface's bounding-box diagonal at rest).
"""

from __future__ import annotations

import numpy as np

__all__ = ["render_error", "frame_times", "relative_error_shifted", "EARLY_FRAMES",
           "ERROR_DEFINITION"]

#: frames of the early-window error (the issue quotes errors after 10 frames)
EARLY_FRAMES = 10

#: frame counts at which the error's growth over the shot is given
GROWTH_POINTS = 8

ERROR_DEFINITION = (
    "err = sqrt(sum_f |u_c,f - u_c,f^ref|^2 / sum_f |u_c,f^ref|^2) on the render vertices "
    f"over the whole shot (err_first_10_frames: over the first {EARLY_FRAMES}); "
    "max_deviation_over_size: the largest |u_c - u_c^ref| of any render vertex in any "
    "frame over the render surface's bounding-box diagonal at rest; err_growth: err over "
    "the first 'frames' frames")


def _relative(d2: float, r2: float) -> float:
    if r2 > 0:
        return float(np.sqrt(d2 / r2))
    return 0.0 if d2 == 0 else float("inf")


def render_error(render: np.ndarray, reference: np.ndarray, size: float) -> dict:
    """Errors of render displacements (F, r, 3) against the reference's (F, r, 3)."""
    d = np.asarray(render, dtype=float) - reference
    d2 = np.sum(d * d, axis=(1, 2))
    r2 = np.sum(reference * reference, axis=(1, 2))
    k = min(EARLY_FRAMES, len(d2))
    dev = float(np.max(np.linalg.norm(d, axis=2))) if d.size else 0.0
    cd, cr = np.cumsum(d2), np.cumsum(r2)
    ends = sorted(set(np.linspace(len(d2) / GROWTH_POINTS, len(d2), GROWTH_POINTS)
                      .round().astype(int).tolist()) - {0})
    return {"err": _relative(float(d2.sum()), float(r2.sum())),
            "err_first_10_frames": _relative(float(d2[:k].sum()), float(r2[:k].sum())),
            "err_growth": {"frames": ends,
                           "err": [_relative(float(cd[f - 1]), float(cr[f - 1])) for f in ends]},
            "max_deviation_over_size": dev / size if size > 0 else float("inf")}


def frame_times(solve_ms, total_ms) -> dict:
    """Median and 90th percentile of per-frame times (ms), solve alone and with the map."""
    solve_ms, total_ms = np.asarray(solve_ms, float), np.asarray(total_ms, float)
    return {"ms_solve_median": float(np.median(solve_ms)),
            "ms_solve_p90": float(np.percentile(solve_ms, 90)),
            "ms_with_map_median": float(np.median(total_ms)),
            "ms_with_map_p90": float(np.percentile(total_ms, 90))}


def relative_error_shifted(reference: np.ndarray, shift: int = 1) -> float:
    """The error of the reference (F, r, 3) against itself ``shift`` frames later: what
    a motion right in every way but one frame late reads (a scale for the errors)."""
    ref = np.asarray(reference, dtype=float)
    if len(ref) <= shift:
        return 0.0
    d = ref[shift:] - ref[:-shift]
    return _relative(float(np.sum(d * d)), float(np.sum(ref[:-shift] ** 2)))
