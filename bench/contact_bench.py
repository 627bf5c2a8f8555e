"""Contact's cost: a shot with its ``contact`` and the same shot without it.

    python3 bench/contact_bench.py shots/demo_contact.yaml --frames 10:30 [--json out.json]
        [--ipc-threads 1]

Runs both through the shot runner (``secondary run``'s path) and prints ms per frame
with and without contact, their ratio, and the time in contact split into broad phase,
CCD and barrier (from each report's per-frame ``contact`` lists). ``cpu_ms_per_frame``
is the whole run's process CPU time over its frames (setup and writing included): on a
machine shared with other work it moves far less than the wall times do, and with
the toolkit on one thread (as contact always runs it: on more its results change from
run to run in the last bits; ``--ipc-threads N`` measures N all the same) it counts one
thread's work.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config.shot import load_shot  # noqa: E402
from pipeline.shot.run import run_shot  # noqa: E402


def _without_contact(shot):
    chars = tuple(replace(c, contact=None) for c in shot.characters)
    return replace(shot, characters=chars, defaults=replace(shot.defaults, contact=None))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("shot")
    ap.add_argument("--frames", default=None, help="A:B")
    ap.add_argument("--json", default=None)
    ap.add_argument("--ipc-threads", type=int, default=None)
    a = ap.parse_args(argv)
    if a.ipc_threads:  # contact runs the toolkit on deps.THREADS (1: reproducible bits)
        import ipctk
        import secondary.contact.deps as deps
        deps.THREADS = a.ipc_threads
        ipctk.set_num_threads(a.ipc_threads)
    shot = load_shot(a.shot)
    frames = None if a.frames is None else tuple(float(x) for x in a.frames.split(":"))
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        # a warm-up, not measured: the process's first solve pays one-time costs (the
        # compiled kernels' loading, first factorisations: 0.7 s on the demo's first
        # frame), which would otherwise be charged to the first run's frames alone
        span = frames or shot.frames  # (the whole shot when its range is the stage's)
        warm = _without_contact(shot).with_overrides(
            frames=None if span is None else (span[0], min(span[0] + 2, span[1])),
            output=Path(tmp) / "warm.usdc")
        run_shot(warm)
        for name, s in (("without", _without_contact(shot)), ("with", shot)):
            s = s.with_overrides(frames=frames, output=Path(tmp) / f"{name}.usdc")
            cpu = time.process_time()
            rep = run_shot(s)
            cpu = time.process_time() - cpu
            c = rep["characters"][0]
            row = {"ms_per_frame": float(np.mean(c["ms_per_frame"])),
                   "cpu_ms_per_frame": 1e3 * cpu / len(c["ms_per_frame"]),
                   "newton_iterations": float(np.mean(c["newton_iterations"]))}
            if "contact" in c:
                k = c["contact"]
                for part in ("ms", "broad_phase_ms", "ccd_ms", "barrier_ms"):
                    row[f"contact_{part}"] = float(np.mean(k[part]))
                row["active_pairs_max"] = int(max(k["active_pairs"]))
                row["ccd_cuts"] = int(sum(k["ccd_cuts"]))
            out[name] = row
    out["ratio"] = out["with"]["ms_per_frame"] / out["without"]["ms_per_frame"]
    out["cpu_ratio"] = out["with"]["cpu_ms_per_frame"] / out["without"]["cpu_ms_per_frame"]
    for name in ("without", "with"):
        print(name, json.dumps(out[name]))
    print(f"ratio {out['ratio']:.2f} cpu_ratio {out['cpu_ratio']:.2f}")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
