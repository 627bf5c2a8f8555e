"""Input and output cost: read and write 200 frames of a 20k-point cache in usdc.

    python bench/usd_io_bench.py [--frames 200] [--points 20000]

Writes a generated point cache to a temporary folder, then times
``usd.read_characters`` on it and ``usd.write_augmented_layer`` of an override of
every frame (best of five runs each).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from pipeline import usd  # noqa: E402


def make_cache(path: Path, frames: int, points: int) -> str:
    """A point-cached icosphere-like mesh with about ``points`` points, jiggling."""
    sub = int(np.ceil(np.log(max(points - 2, 10) / 10) / np.log(4)))
    mesh = trimesh.creation.icosphere(subdivisions=sub)
    X = mesh.vertices[:points] if len(mesh.vertices) > points else mesh.vertices
    faces = mesh.faces[np.all(mesh.faces < len(X), axis=1)]
    f = np.arange(1, frames + 1)
    P = X[None] * (1.0 + 0.05 * np.sin(0.3 * f[:, None, None] + X[None, :, :1]))
    usd.write_mesh_cache(path, "/Cache/Body", P, faces, f)
    return "/Cache/Body"


def best(f, n=5):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--points", type=int, default=20000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        src = Path(d) / "cache.usdc"
        prim = make_cache(src, args.frames, args.points)
        t_read, (chars, _) = best(lambda: usd.read_characters(src, prims=[prim]))
        ch = chars[0]
        local = usd.world_to_local(ch.primary_points, ch.mesh_to_world)
        out = Path(d) / "out.usdc"
        t_write, _ = best(lambda: usd.write_augmented_layer(out, src, {prim: local}, ch.frames))
        print(f"{ch.n_frames} frames x {ch.n_points} points: read {1000 * t_read:.0f} ms, "
              f"write {1000 * t_write:.0f} ms, together {1000 * (t_read + t_write):.0f} ms "
              "(best of 5)")


if __name__ == "__main__":
    main()
