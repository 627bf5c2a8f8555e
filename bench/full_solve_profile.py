"""Where a whole frame of the full-space solve goes, per term.

    PYTHONPATH=. python3 bench/full_solve_profile.py SHOT.yaml [--frames A:B] [--top N]

Runs ``secondary run`` on the shot under ``cProfile`` (whole frames: the Hessians are
formed only where Newton refactorises) and prints, per simulated frame, the time spent
inside each term of the solve (cumulative time of the function that does it), then the
``--top`` functions by their own time. A term's time includes the terms it calls (the
SVD is inside the energies, gradients and Hessians); ``share`` is of the whole run.
The kernels in use (``SECONDARY_KERNELS``) are printed on the first line. Profiling
adds some overhead per Python call; compare tables made the same way.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import sys
import tempfile
from pathlib import Path

#: (label, module file suffix, function name): the terms of a frame
TERMS = (
    ("Newton solve (whole)", "secondary/newton.py", "newton"),
    ("  gradient (elastic + inertia)", "secondary/incremental_potential.py", "gradient"),
    ("    elastic gradient", "secondary/elastic.py", "gradient"),
    ("  Hessian (all terms)", "secondary/incremental_potential.py", "hessian"),
    ("    element Hessians (material)", "secondary/elastic.py", "element_hessians"),
    ("      PSD/eigensystem Hessian", "secondary/materials/eigensystem.py", "eigensystem_hessian"),
    ("      tet 12x12 blocks (D^T H D)", "secondary/assembly.py", "tet_element_hessians"),
    ("    sparse assembly (scatter)", "secondary/assembly.py", "assemble"),
    ("  KKT factor (CHOLMOD + Schur)", "secondary/constraint.py", "factor"),
    ("    CHOLMOD numeric factor", "secondary/linsolve.py", "factor"),
    ("  KKT solve", "secondary/constraint.py", "solve"),
    ("  line search (energy differences)", "secondary/incremental_potential.py", "difference"),
    ("    element energies", "secondary/elastic.py", "element_energies"),
    ("  feasible step (inversion-aware)", "secondary/incremental_potential.py", "max_step"),
    ("3x3 SVD (all callers)", "secondary/materials/svd.py", "svd_rv"),
    ("deformation gradients", "secondary/elastic.py", "_deformation_gradients"),
    ("compiled kernels (all)", "secondary/kernels/", None),
    ("begin_step (damping K_R, reference)", "secondary/incremental_potential.py", "begin_step"),
    ("Solver.step (frame)", "secondary/solver.py", "step"),
)


def _frames_of(report: dict) -> int:
    return sum(len(c.get("ms_per_frame", [])) for c in report.get("characters", []))


def profile(shot: str, frames: str | None):
    """Run the shot under cProfile; returns (pstats.Stats, report dict)."""
    import json

    from pipeline.cli import main

    out = Path(tempfile.mkdtemp(prefix="profile_")) / "out.usdc"
    argv = ["run", shot, "--out", str(out)]
    if frames:
        argv += ["--frames", frames]
    prof = cProfile.Profile()
    prof.enable()
    code = main(argv)
    prof.disable()
    if code != 0:
        sys.exit(f"secondary run exited with {code}")
    report = json.loads(Path(str(out) + ".report.json").read_text())
    return pstats.Stats(prof), report


def term_table(stats: pstats.Stats, n_frames: int) -> list[tuple[str, float, int]]:
    """(label, ms per frame, calls per frame) of every term found."""
    rows = []
    for label, path, name in TERMS:
        total, calls = 0.0, 0
        for (file, _, func), (cc, nc, tt, ct, callers) in stats.stats.items():
            if path not in file.replace(os.sep, "/"):
                continue
            if name is None:
                total += tt
                calls += nc
            elif func == name:
                total += ct
                calls += nc
        rows.append((label, 1e3 * total / n_frames, calls / n_frames))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("shot")
    parser.add_argument("--frames", default=None, help="A:B, as for secondary run")
    parser.add_argument("--top", type=int, default=15)
    args = parser.parse_args(argv)
    stats, report = profile(args.shot, args.frames)
    n = max(_frames_of(report), 1)
    try:
        from secondary.kernels import active_kernels
    except ImportError:  # a checkout from before the compiled kernels
        def active_kernels():
            return "numpy"

    ch = report["characters"][0]
    wall = sorted(ch["ms_per_frame"])[len(ch["ms_per_frame"]) // 2]
    its = sum(ch["newton_iterations"]) / len(ch["newton_iterations"])
    whole = 1e3 * stats.total_tt / n
    print(f"kernels: {active_kernels()}; {n} frames; median {wall:.0f} ms/frame (report); {its:.1f} Newton iterations/frame; profiled {whole:.0f} ms/frame")
    print(f"| term | ms/frame | calls/frame | share |")
    print(f"|---|---:|---:|---:|")
    for label, ms, calls in term_table(stats, n):
        if calls:
            print(f"| {label} | {ms:.1f} | {calls:.1f} | {ms / whole:.0%} |")
    buf = io.StringIO()
    stats.stream = buf
    stats.sort_stats("tottime").print_stats(args.top)
    print(buf.getvalue())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
