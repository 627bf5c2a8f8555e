"""Two checkouts of the project timed on one shot in turn (old, new, old, new, ...).

    python3 bench/side_by_side.py --old ../old-checkout --new . SHOT.yaml \\
        [--frames A:B] [--repeats 3] [--env KEY=VALUE ...] [--new-env KEY=VALUE ...]

Each run is ``bench/frame_times.py SHOT`` (this checkout's script) with ``PYTHONPATH``
set to the side's checkout, so each imports its own code, in a fresh process. Per run
it prints the median wall and CPU ms per frame of the solve (``Solver.step``), the
largest frame and the Newton iterations; then per side the best of the runs and the
old/new ratios (best, and run by run). On a shared, noisy machine quote the ratios, and
the CPU ones first: other load inflates wall time far more than CPU time. ``--env`` is
given to both sides, ``--new-env`` to the new one only (e.g. ``SECONDARY_KERNELS=numpy``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

FRAME_TIMES = Path(__file__).with_name("frame_times.py")


def run_once(checkout: Path, shot: str, frames: str | None, env_extra: dict) -> dict:
    cmd = [sys.executable, str(FRAME_TIMES), shot] + (["--frames", frames] if frames else [])
    env = dict(os.environ, PYTHONPATH=str(checkout), **env_extra)
    out = subprocess.run(cmd, env=env, cwd=str(checkout), check=True, capture_output=True,
                         text=True).stdout
    data = json.loads(out.strip().splitlines()[-1])
    w, c, it = data["wall_ms"], data["cpu_ms"], data["iterations"]
    return {"wall": statistics.median(w), "cpu": statistics.median(c), "max_wall": max(w),
            "iterations": sum(it) / len(it), "max_iterations": max(it), "frames": len(w),
            "over_5s": sum(1 for m in w if m > 5000), "over_10s": sum(1 for m in w if m > 1e4),
            "kernels": data["kernels"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("shot")
    ap.add_argument("--old", required=True, type=Path)
    ap.add_argument("--new", required=True, type=Path)
    ap.add_argument("--frames", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--env", action="append", default=[])
    ap.add_argument("--new-env", action="append", default=[])
    args = ap.parse_args(argv)
    env = dict(kv.split("=", 1) for kv in args.env)
    new_env = dict(env, **dict(kv.split("=", 1) for kv in args.new_env))
    shot = str(Path(args.shot).resolve())
    rows = {"old": [], "new": []}
    for r in range(args.repeats):
        for side in ("old", "new"):
            res = run_once(getattr(args, side).resolve(), shot, args.frames,
                           new_env if side == "new" else env)
            rows[side].append(res)
            print(f"run {r + 1} {side} ({res['kernels']}): median {res['wall']:.0f} ms/frame "
                  f"wall, {res['cpu']:.0f} CPU; max {res['max_wall']:.0f}; "
                  f"{res['iterations']:.1f} iterations/frame (max {res['max_iterations']}); "
                  f"{res['over_5s']} frames over 5 s, {res['over_10s']} over 10 s",
                  flush=True)
    for key in ("cpu", "wall"):
        best = {s: min(x[key] for x in rows[s]) for s in rows}
        pairs = [o[key] / n[key] for o, n in zip(rows["old"], rows["new"])]
        print(f"{key}: best median old {best['old']:.0f} ms/frame, new {best['new']:.0f}; "
              f"old/new {best['old'] / best['new']:.2f} (run by run: "
              + ", ".join(f"{p:.2f}" for p in pairs) + ")")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
