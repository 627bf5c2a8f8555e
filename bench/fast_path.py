"""The fast path of a subspace as `secondary run` runs it: ms a frame and where a run goes.

    python3 bench/fast_path.py SHOT.yaml [SHOT.yaml ...] [--repeats 3]

For each shot (a character with a ``subspace`` of skinning eigenmodes), runs
``secondary run`` in-process ``--repeats`` times (the subspace cache is built by the first
run and loaded by the others) and prints one JSON line per shot:

- ``ms_per_frame_median``: the report's median ``ms_per_frame`` (wall: the reduced solve
  and the map to the points written), best of the runs;
- ``cpu_ms_per_frame_median``: the same frames' CPU time (``FastFrames.step`` wrapped with
  ``time.process_time``: what a shared machine's other load disturbs least), best of the
  runs;
- ``run_seconds``: the whole run in-process (best), and its parts: ``setup_seconds``
  (reading the input, the sim mesh, the embedding, the solver from the cache),
  ``frames_seconds`` (the frame loop, every per-frame step of the pipeline included) and
  ``write_seconds`` (the layer and the report);
- the sim mesh's size, the render vertices, the iterations a frame.

Python's own start and imports are not in ``run_seconds`` (about a second).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def _one_run(shot_path: Path, out: Path) -> dict:
    import pipeline.shot.simulate as simulate_module
    from pipeline.config import load_shot
    from pipeline.shot.run import run_shot
    from secondary.subspace.fast_frames import FastFrames

    cpu, marks = [], {}
    step, simulate_fast = FastFrames.step, simulate_module.simulate_fast

    def timed_step(self, *args, **kw):
        c0 = time.process_time()
        res = step(self, *args, **kw)
        cpu.append(1e3 * (time.process_time() - c0))
        return res

    def timed_simulate(*args, **kw):  # the frame loop (simulate calls it by this name)
        marks["frames_start"] = time.perf_counter()
        res = simulate_fast(*args, **kw)
        marks["frames_end"] = time.perf_counter()
        return res

    FastFrames.step, simulate_module.simulate_fast = timed_step, timed_simulate
    try:
        shot = load_shot(shot_path).with_overrides(output=out)
        t0 = time.perf_counter()
        report = run_shot(shot)
        t1 = time.perf_counter()
    finally:
        FastFrames.step, simulate_module.simulate_fast = step, simulate_fast
    c = report["characters"][0]
    if "frames_start" not in marks:
        raise SystemExit(f"{shot_path}: its first character did not run the fast path (a "
                         "subspace of skinning eigenmodes is needed)")
    return {"ms": float(np.median(c["ms_per_frame"])), "cpu": float(np.median(cpu)),
            "run": t1 - t0, "setup": marks["frames_start"] - t0,
            "frames": marks["frames_end"] - marks["frames_start"],
            "write": t1 - marks["frames_end"], "iterations": float(np.mean(c["newton_iterations"])),
            "n_frames": len(c["ms_per_frame"]), "sim_mesh": c.get("sim_mesh"),
            "render_points": c.get("render_points")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("shots", nargs="+")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    with tempfile.TemporaryDirectory() as tmp:
        for shot in args.shots:
            runs = [_one_run(Path(shot), Path(tmp) / f"{Path(shot).stem}.usdc")
                    for _ in range(args.repeats)]
            best = min(runs[1:] or runs, key=lambda r: r["run"])  # the first builds the cache
            print(json.dumps({
                "shot": shot, "frames": best["n_frames"], "sim_mesh": best["sim_mesh"],
                "render_points": best["render_points"],
                "ms_per_frame_median": round(min(r["ms"] for r in runs), 3),
                "cpu_ms_per_frame_median": round(min(r["cpu"] for r in runs), 3),
                "iterations_per_frame": round(best["iterations"], 2),
                "run_seconds": round(best["run"], 2),
                "setup_seconds": round(best["setup"], 2),
                "frames_seconds": round(best["frames"], 3),
                "write_seconds": round(best["write"], 2)}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
