"""Preview cost: render and encode a 20k-triangle cache at 512 x 512.

    python bench/preview_bench.py [--frames 96] [--size 512x512] [--subdivisions 5]

Writes a generated point cache (an icosphere of 20,480 triangles, wobbling) to a
temporary folder and reports, per frame:

* render: `preview_frames` (raster, shading, ground, text), USD reading excluded;
* render + MP4: the same frames through the H.264 writer, `close` (the encoder's
  flush) included, divided by the frames: the number the 30 ms target is about;
* render + GIF and render + PNG, the same way;
* CPU time beside wall time (this process, and ffmpeg's), since a busy machine inflates
  wall time;
* the numba kernels' first-call cost: compiling them from nothing (a fresh cache
  folder, in a subprocess) and loading them from numba's on-disk cache.

Numbers are medians (and the best) over ``--repeat`` runs; results also go to
``bench/results/preview_bench.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from pipeline import usd  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def make_cache(path: Path, frames: int, subdivisions: int) -> int:
    """A point-cached icosphere (20 * 4**subdivisions triangles) wobbling; returns the
    triangle count."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    X = np.asarray(m.vertices)
    f = np.arange(1, frames + 1, dtype=float)
    wob = 0.08 * np.sin(0.4 * f[:, None] + 3.0 * X[None, :, 1])
    P = X[None] * (1.0 + wob[..., None]) + np.stack(
        [0.3 * np.sin(0.1 * f), 0.2 * np.abs(np.sin(0.2 * f)), 0 * f], axis=1)[:, None]
    usd.write_mesh_cache(path, "/Bench/Ball", P, np.asarray(m.faces), f)
    return int(m.faces.shape[0])


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _time_output(cache: Path, out: Path | None, size, frames: int, repeat: int) -> dict:
    """Median ms per frame of rendering (and writing to `out`, when given): wall time,
    this process's CPU time, and the CPU time of child processes (ffmpeg)."""
    from pipeline.preview import PreviewOptions, preview_frames
    from pipeline.preview.encode import open_writer

    opts = PreviewOptions(size=size)
    runs, cpu, child = [], [], []
    for _ in range(repeat):
        info: dict = {}
        gen = preview_frames(cache, options=opts, info=info)
        first = next(gen)  # reading, framing and the first frame: not per-frame cost
        writer = None
        if out is not None:
            writer = open_writer(out, size[0], size[1], info["fps"], frames)
        t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu()
        if writer is not None:
            writer.write(first[1], first[0])
        n = 1
        for frame, rgb in gen:
            if writer is not None:
                writer.write(rgb, frame)
            n += 1
        if writer is not None:
            writer.close()
        runs.append(1000.0 * (time.perf_counter() - t0) / (n - 1))
        cpu.append(1000.0 * (time.process_time() - c0) / (n - 1))
        child.append(1000.0 * (_children_cpu() - k0) / (n - 1))
    return {"ms_per_frame": float(np.median(runs)), "best_ms_per_frame": float(min(runs)),
            "runs": runs,
            "cpu_ms_per_frame": float(np.median(cpu)),
            "child_cpu_ms_per_frame": float(np.median(child))}


_FIRST_CALL = """
import time, numpy as np, trimesh
t0 = time.perf_counter()
from pipeline.preview.raster import Rasteriser, Look
from pipeline.preview.camera import Camera
m = trimesh.creation.icosphere(subdivisions=2)
r = Rasteriser(64, 64, Look())
t1 = time.perf_counter()
r.render(np.asarray(m.vertices), np.asarray(m.faces), Camera((0, 0, 5.0), (0, 0, 0), (0, 1.0, 0)))
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def first_call_cost() -> dict:
    """Seconds for the kernels' first call: compiled from nothing, then from the cache."""
    with tempfile.TemporaryDirectory() as cache_dir:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=str(ROOT))
        out = {}
        for key in ("compile", "cached"):
            res = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, cwd=ROOT,
                                 capture_output=True, text=True, check=True)
            imp, call = (float(v) for v in res.stdout.split())
            out[key] = {"import_s": imp, "first_render_s": call}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=96)
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--subdivisions", type=int, default=5, help="icosphere level (5: 20,480 "
                                                                "triangles)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "preview_bench.json"))
    args = ap.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    from pipeline.preview import PreviewOptions

    results = {"size": list(size), "frames": args.frames,
               "render_threads": PreviewOptions().threads, "cpus": os.cpu_count(),
               "load_average": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cache = tmp / "ball.usdc"
        results["triangles"] = make_cache(cache, args.frames, args.subdivisions)
        from pipeline.preview import render_preview

        render_preview(cache, tmp / "warm.png", options=PreviewOptions(size=size, frames=(1, 1)))
        t = time.perf_counter()
        render_preview(cache, tmp / "setup.mp4", options=PreviewOptions(size=size, frames=(1, 2)))
        results["setup_s"] = time.perf_counter() - t
        rows = [("render", None), ("render + MP4", tmp / "b.mp4"),
                ("render + GIF", tmp / "b.gif"), ("render + PNG", tmp / "b.####.png")]
        for name, out in rows:
            r = _time_output(cache, out, size, args.frames, args.repeat)
            results[name] = r
            print(f"{name:14s} {r['ms_per_frame']:7.1f} ms/frame wall (best "
                  f"{r['best_ms_per_frame']:.1f})  "
                  f"{r['cpu_ms_per_frame']:6.1f} ms CPU here  "
                  f"{r['child_cpu_ms_per_frame']:6.1f} ms CPU in ffmpeg  (runs: "
                  + ", ".join(f"{v:.1f}" for v in r["runs"]) + ")")
        for ext in ("mp4", "gif"):
            results[f"{ext}_bytes"] = (tmp / f"b.{ext}").stat().st_size
    fc = first_call_cost()
    results["first_call"] = fc
    print(f"{results['triangles']} triangles at {size[0]}x{size[1]}, {args.frames} frames, "
          f"{results['render_threads']} render thread(s) on {results['cpus']} CPUs, load "
          f"average {results['load_average']:.1f} at the start")
    print(f"first call: {fc['compile']['first_render_s']:.2f} s compiling the kernels, "
          f"{fc['cached']['first_render_s']:.2f} s loading them from numba's cache "
          f"(import {fc['cached']['import_s']:.2f} s)")
    print(f"setup (open, read, frame; 2 frames): {results['setup_s']:.2f} s")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
