"""Per-frame wall and CPU time of the solve, for one shot, in the checkout on PYTHONPATH.

    PYTHONPATH=CHECKOUT python3 bench/frame_times.py SHOT.yaml [--frames A:B]

Wraps ``secondary.solver.Solver.step`` (the whole frame: every Newton iteration, every
substep) with ``time.perf_counter`` and ``time.process_time``, runs ``secondary run``
in-process and prints one JSON line: ``wall_ms`` and ``cpu_ms`` per frame (CPU time is
what a shared machine's other load disturbs least), Newton ``iterations`` and ``factorizations`` per frame and
the kernels in use. Works on checkouts from before the compiled kernels too.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("shot")
    ap.add_argument("--frames", default=None)
    args = ap.parse_args(argv)
    import secondary.solver as solver_module
    from pipeline.cli import main as cli

    wall, cpu, its, facs = [], [], [], []
    step = solver_module.Solver.step

    def timed(self, u_r):
        w0, c0 = time.perf_counter(), time.process_time()
        res = step(self, u_r)
        wall.append(1e3 * (time.perf_counter() - w0))
        cpu.append(1e3 * (time.process_time() - c0))
        its.append(res.iterations)
        facs.append(getattr(res, "factorizations", None))
        return res

    solver_module.Solver.step = timed
    out = Path(tempfile.mkdtemp(prefix="frame_times_")) / "out.usdc"
    argv = ["run", args.shot, "--out", str(out)] + (["--frames", args.frames] if args.frames else [])
    code = cli(argv)
    try:
        from secondary.kernels import active_kernels
        kernels = active_kernels()
    except ImportError:
        kernels = "numpy"
    print(json.dumps({"exit": code, "kernels": kernels, "wall_ms": wall, "cpu_ms": cpu,
                      "iterations": its, "factorizations": facs}))
    return code


if __name__ == "__main__":
    sys.exit(main())
