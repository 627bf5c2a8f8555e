"""What the animator's dials cost and how exactly they hold, on the demo character.

    python bench/dials_bench.py [--resolutions 8,14,20,28] [--repeats 3] [--frames 48]

Per voxel resolution of the demo's sim mesh: the time to solve the body's first
constrained mode (``secondary.dials.first_constrained_mode``: what ``jiggle`` and
``damping_ratio`` cost once per character before the first frame), best of
``--repeats``, beside the median time of a frame of the full-space solve with the
material the dial gives, so the one-off cost reads as frames of the shot; and the
frequency the dialled material's first mode comes out at, against the 2.5 Hz dial
(re-solved from the derived modulus). One BLAS thread. Writes
``bench/results/dials_bench.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import pipeline  # noqa: F401  (first: the BLAS threads)
from pipeline.config.shot import shot_from_dict
from pipeline.demo.shot import build_demo_cache
from pipeline.shot.simulate import make_solver
from pipeline.shot.usd_shot import usd_characters
from secondary.dials import first_constrained_mode

REPO = Path(__file__).resolve().parents[1]
DIAL = 2.5


def _character(cache: Path, out: Path, resolution: int):
    shot = shot_from_dict({"input": str(cache), "output": str(out), "characters": [{
        "prim": "/Demo/blob", "sim_mesh": {"type": "voxel", "resolution": resolution},
        "material": {"model": "arap", "jiggle": DIAL, "damping_ratio": 0.1,
                     "poisson_ratio": 0.45}}]})
    return usd_characters(shot)[1][0][2]


def _row(sim, repeats: int, frames: int) -> dict:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        mode = first_constrained_mode(sim.mesh, sim.material, sim.J, sim.settings)
        times.append(time.perf_counter() - t)
    solver, _ = make_solver(sim)
    frame_ms = []
    for i in range(min(frames, len(sim.frames))):
        t = time.perf_counter()
        solver.step(sim.rig_displacement(i))
        frame_ms.append(1e3 * (time.perf_counter() - t))
    mode_s = min(times)
    ms = statistics.median(frame_ms)
    return {"tets": sim.mesh.n_tets, "vertices": sim.mesh.n_vertices,
            "mode_s": mode_s, "frame_ms_median": ms, "mode_in_frames": 1e3 * mode_s / ms,
            "first_mode_hz": mode.hz, "dial_hz": DIAL,
            "relative_error": abs(mode.hz - DIAL) / DIAL,
            "youngs_modulus": sim.info["material"]["youngs_modulus"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--resolutions", default="8,14,20,28")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--frames", type=int, default=48)
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "demo_anim.usdc"
        build_demo_cache(cache)
        for res in (int(r) for r in args.resolutions.split(",")):
            sim = _character(cache, Path(tmp) / "out.usdc", res)
            rows.append({"resolution": res} | _row(sim, args.repeats, args.frames))
            r = rows[-1]
            print(f"res {res:3d}  {r['tets']:7d} tets  mode {r['mode_s'] * 1e3:8.1f} ms  "
                  f"frame {r['frame_ms_median']:8.1f} ms  = {r['mode_in_frames']:5.2f} frames  "
                  f"first mode {r['first_mode_hz']:.6f} Hz (dial {DIAL})  "
                  f"E {r['youngs_modulus']:.4g} Pa")
    out = REPO / "bench" / "results" / "dials_bench.json"
    out.write_text(json.dumps({"dial_hz": DIAL, "repeats": args.repeats, "rows": rows},
                              indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
