"""Jiggle amplitude against frame rate: backward Euler, BDF2 and max_time_step substeps.

    python bench/stability/amplitude_vs_frame_rate.py [--fps 24 30 48 60 120 240]

Two scenes of ``tests/stability/scenes.py``, each jerked up and stopped over 0.25 s and
left to ring: the 3 m bar with strain from the rest shape, and the thick bar with
momentum leaking and strain from the rig's shape (a USD shot's defaults). For each
integrator and frame rate it reports the amplitude of the free oscillation (the largest
|u_c - mean u_c| over 0.4 to 1.4 s) relative to a converged reference (BDF2 at 960 fps),
Newton iterations and the wall time per frame. Writes a
table to stdout and ``bench/results/stability_amplitude.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from secondary.solver import Solver, SolverSettings  # noqa: E402
from pipeline.demo.bars import Bar, jerk_and_stop, material  # noqa: E402

METHODS = {
    "backward_euler": {},
    "bdf2": {"integrator": "bdf2"},
    "backward_euler, max_time_step 1/240": {"max_time_step": 1 / 240},
}
SCENES = {
    "bar, rest shape": (lambda: Bar(), {}),
    "thick bar, leaking, rig shape": (lambda: Bar(cells=(6, 3, 3), width=0.6),
                                      {"momentum_leaking": True, "rest_shape": "rig"}),
}
WINDOW = (0.4, 1.4)


def ring(bar, fps, settings):
    """(amplitude (m), Newton iterations per frame, ms per frame)."""
    s = Solver(bar.mesh, material("arap", 1e5, 0.4), bar.J,
               SolverSettings(time_step=1.0 / fps, **settings))
    s.reset(jerk_and_stop(bar, 0.0))
    u, its, t0 = [], 0, time.perf_counter()
    n = int(round(WINDOW[1] * fps))
    for k in range(1, n + 1):
        t = k / fps
        r = s.step(jerk_and_stop(bar, t))
        its += r.iterations
        if t >= WINDOW[0]:
            u.append(r.u_c)
    ms = 1000.0 * (time.perf_counter() - t0) / n
    u = np.array(u)
    return float(np.abs(u - u.mean(axis=0)).max()), its / n, ms


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fps", type=float, nargs="+", default=[24, 30, 48, 60, 120, 240])
    ap.add_argument("--reference-fps", type=float, default=960)
    args = ap.parse_args()
    results = []
    for scene, (make, extra) in SCENES.items():
        bar = make()
        ref, _, _ = ring(bar, args.reference_fps, {"integrator": "bdf2"} | extra)
        print(f"\n{scene}: reference amplitude {ref / bar.size:.4f} of the size "
              f"(BDF2 at {args.reference_fps:g} fps)")
        print("| method | " + " | ".join(f"{f:g} fps" for f in args.fps) + " |")
        print("|---|" + "---|" * len(args.fps))
        for name, settings in METHODS.items():
            row = []
            for fps in args.fps:
                amp, its, ms = ring(bar, fps, settings | extra)
                results.append({"scene": scene, "method": name, "fps": fps,
                                "amplitude": amp / ref, "newton_iterations_per_frame": its,
                                "ms_per_frame": ms})
                row.append(f"{amp / ref:.2f} ({ms:.0f} ms, {its:.1f} it.)")
            print(f"| {name} | " + " | ".join(row) + " |")
    out = REPO / "bench" / "results" / "stability_amplitude.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"\namplitude: of the reference's (ms and Newton iterations per frame). Wrote {out}")


if __name__ == "__main__":
    main()
