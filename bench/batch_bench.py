"""Batch scaling and the fixed cost of a job, on real worker processes.

    python bench/batch_bench.py [--shots 4] [--resolution 24] [--frames 48]
                                [--workers 1,2] [--repeats 1] [--backend local] [--tiny 8]

1. Scaling: the same batch of ``--shots`` equal shots (the demo character on a voxel sim
   mesh of ``--resolution``, ``--frames`` frames: at least 20 s each on this machine) run
   with each worker count (``--force``, so every shot simulates), ``--repeats`` times in
   alternating order; the wall-time ratio of 1 worker to N workers, from the fastest run
   of each (the least disturbed by other work). The goal on this 2-core machine is at
   least 1.8x for 2.
2. Fixed cost per job: ``--tiny`` one-frame shots on 1 worker. ``startup`` is the time from
   starting the worker process to its imports done; ``in-job overhead`` is a job's wall
   time less its solve (reading the stage, building the sim mesh, hashing the inputs,
   writing the cache and report); ``per job`` is the batch's wall time over its jobs.

Writes ``bench/results/batch_bench.json`` and prints a table. Other work on the cores
distorts the numbers, so the bench also measures a control before each scaling run: the
same pure-Python loop in 1 process and in N at once, whose throughput ratio is the
parallelism the machine offers at that moment (N when it is idle), printed with the load
average.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import yaml

import pipeline  # noqa: F401  (first: the BLAS threads)
from pipeline.batch import run_batch
from pipeline.demo.shot import build_demo_cache

REPO = Path(__file__).resolve().parents[1]


def make_batch(folder: Path, cache: Path, n: int, resolution: int, frames: int,
               name: str) -> Path:
    """``n`` equal shots of the demo character and a batch file listing them."""
    shots = []
    for i in range(n):
        shot = folder / f"{name}_{i:02d}.yaml"
        shot.write_text(yaml.safe_dump({
            "input": str(cache), "output": f"out/{name}_{i:02d}.usdc",
            "frames": [1, frames],
            "characters": [{"prim": "/Demo/blob",
                            "sim_mesh": {"type": "voxel", "resolution": resolution}}]}))
        shots.append(shot.name)
    batch = folder / f"{name}.yaml"
    batch.write_text(yaml.safe_dump({"shots": shots}))
    return batch


SPIN = "import time\nt=time.perf_counter()\nx=0\nfor i in range(20_000_000): x+=i\n" \
       "print(time.perf_counter()-t)"


def parallelism(n: int) -> float:
    """Throughput of ``n`` CPU-bound processes at once over one alone (n when idle)."""
    import subprocess
    import sys

    def spin(k):
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", SPIN], stdout=subprocess.DEVNULL)
                 for _ in range(k)]
        for q in procs:
            q.wait()
        return time.perf_counter() - t0

    one = spin(1)
    return round(n * one / spin(n), 2) if n > 1 else 1.0


def run(batch: Path, workers: int, backend: str) -> dict:
    t0 = time.perf_counter()
    o = run_batch(batch, backend=backend, workers=workers, force=True, quiet=True,
                  summary=batch.with_suffix(f".w{workers}.summary.json"))
    wall = time.perf_counter() - t0
    shots = o.summary["shots"]
    bad = [e for e in shots if e["status"] != "ok"]
    if bad:
        raise SystemExit(f"shots failed: {bad}")
    sim = [e["ms_per_frame"] * (e["frames"][1] - e["frames"][0] + 1) / 1000 for e in shots]
    return {"workers": workers, "wall_s": round(wall, 2),
            "shot_wall_s": [e["wall_s"] for e in shots],
            "shot_solve_s": [round(s, 2) for s in sim],
            "startup_s": [e.get("startup_s") for e in shots]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--shots", type=int, default=4)
    p.add_argument("--resolution", type=int, default=24)
    p.add_argument("--frames", type=int, default=48)
    p.add_argument("--workers", default="1,2", help="worker counts, comma separated")
    p.add_argument("--repeats", type=int, default=1, help="runs of each worker count")
    p.add_argument("--backend", default="local", choices=("local", "dask"))
    p.add_argument("--tiny", type=int, default=8, help="one-frame shots for the fixed cost")
    p.add_argument("--out", default=str(REPO / "bench" / "results" / "batch_bench.json"))
    args = p.parse_args(argv)
    counts = [int(w) for w in args.workers.split(",")]

    with tempfile.TemporaryDirectory(prefix="batch_bench_") as tmp:
        folder = Path(tmp)
        cache = folder / "anim.usdc"
        build_demo_cache(cache)
        results = {"machine": {"cores": len(os.sched_getaffinity(0)),
                               "load_before": os.getloadavg()},
                   "backend": args.backend, "shots": args.shots,
                   "resolution": args.resolution, "frames": args.frames}

        big = make_batch(folder, cache, args.shots, args.resolution, args.frames, "equal")
        runs = {w: [] for w in counts}
        for k in range(args.repeats):
            for w in (counts if k % 2 == 0 else counts[::-1]):
                control = parallelism(w)
                r = run(big, w, args.backend)
                r["machine_parallelism"] = control
                r["load"] = os.getloadavg()
                runs[w].append(r)
        scaling = [min(runs[w], key=lambda r: r["wall_s"]) for w in counts]
        base = scaling[0]["wall_s"]
        for r in scaling:
            r["speedup"] = round(base / r["wall_s"], 3)
        results["scaling"] = scaling
        results["all_runs"] = {str(w): [r["wall_s"] for r in runs[w]] for w in counts}

        tiny = make_batch(folder, cache, args.tiny, 2, 1, "tiny")
        t = run(tiny, 1, args.backend)
        startup = [s for s in t["startup_s"] if s is not None]
        results["fixed_cost"] = {
            "jobs": args.tiny, "batch_wall_s": t["wall_s"],
            "per_job_s": round(t["wall_s"] / args.tiny, 3),
            "startup_s": round(statistics.median(startup), 3) if startup else None,
            "in_job_overhead_s": round(statistics.median(
                w - s for w, s in zip(t["shot_wall_s"], t["shot_solve_s"])), 3)}
        results["machine"]["load_after"] = os.getloadavg()

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1) + "\n")

    print(f"{args.shots} equal shots: demo character, voxel resolution {args.resolution}, "
          f"{args.frames} frames ({args.backend} backend, {results['machine']['cores']} cores)")
    print(f"{'workers':>8} {'wall s':>8} {'speedup':>8} {'shot s (mean)':>14} {'solve s':>8}"
          f" {'machine offers':>15} {'load (1 min)':>13}")
    for r in scaling:
        print(f"{r['workers']:>8} {r['wall_s']:>8.1f} {r['speedup']:>7.2f}x "
              f"{statistics.mean(r['shot_wall_s']):>14.1f} "
              f"{statistics.mean(r['shot_solve_s']):>8.1f} {r['machine_parallelism']:>14.2f}x"
              f" {r['load'][0]:>13.2f}")
    print("all runs (wall s): " + "; ".join(f"{w} worker(s): {v}"
                                           for w, v in results["all_runs"].items()))
    fc = results["fixed_cost"]
    print(f"fixed cost per job ({fc['jobs']} one-frame shots, 1 worker): {fc['per_job_s']:.2f} s"
          f" a job; worker start and imports {fc['startup_s']} s; in-job overhead "
          f"{fc['in_job_overhead_s']} s")
    print(f"load average before {results['machine']['load_before']}, after "
          f"{results['machine']['load_after']}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
