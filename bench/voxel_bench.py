"""The voxel sim mesh's cost: the lattice of an icosphere at several resolutions.

    python bench/voxel_bench.py [--resolutions 20,40,60] [--repeats 3]

Best of ``repeats`` runs each (after one warm-up), with the cells and tets made. The
tests check that a fine lattice is whole and valid; its speed is measured here.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import trimesh  # noqa: E402

from pipeline.simmesh.voxel import voxel_tet_mesh  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolutions", default="20,40,60")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    s = trimesh.creation.icosphere(subdivisions=4)
    voxel_tet_mesh(s.vertices, s.faces, 8)  # warm up
    print(f"{'resolution':>10} {'cells':>9} {'tets':>9} {'best s':>8}")
    for res in (int(r) for r in args.resolutions.split(",")):
        best = float("inf")
        for _ in range(max(1, args.repeats)):
            t0 = time.perf_counter()
            X, T = voxel_tet_mesh(s.vertices, s.faces, res)
            best = min(best, time.perf_counter() - t0)
        print(f"{res:>10} {len(T) // 6:>9} {len(T):>9} {best:>8.3f}")


if __name__ == "__main__":
    main()
