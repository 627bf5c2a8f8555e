"""``secondary bench``: speed against error on the reference scenes.

For each scene and material model: a converged reference solve (Newton tolerance
``reference_tolerance``), then solves at looser tolerances, each reported as ms per
frame, Newton iterations per frame and the error against the reference,

    error = max_frames |u_c - u_c_ref|_inf / max_frames |u_c_ref|_inf

(the largest deviation of the secondary motion relative to its largest amplitude). The
table goes to ``echo``, the numbers to ``<out>/bench.json`` and, when matplotlib is
installed, a plot of ms per frame against error to ``<out>/bench.png``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .config import ShotConfig, shot_from_dict
from .refscene import reference_scene_path, read_reference_scene
from .refshot import reference_character
from .report import versions, write_json_atomic
from .simulate import simulate

__all__ = ["run_bench", "bench_case"]

TOLERANCES = (1e-2, 1e-3, 1e-4, 1e-6)


def _shot(scene: str, model: str, frames: int, tolerance: float,
          reference: bool = False) -> ShotConfig:
    path = reference_scene_path(scene)
    # the reference: exact Newton (no reused factorisations) with room to converge
    solver = {"tolerance": tolerance, "max_iterations": 200 if reference else 50,
              "reuse_factorization": not reference}
    return shot_from_dict({
        "input": str(path), "output": "unused.usdc", "frames": [0, frames - 1],
        "defaults": {"material": {"model": model}}, "solver": solver}, None)


def bench_case(scene: str, model: str, frames: int, reference_tolerance: float,
               tolerances=TOLERANCES, echo=None) -> dict:
    """One scene and model: the reference solve and the looser ones, as a dict."""
    sc = read_reference_scene(reference_scene_path(scene))
    frames = min(frames, sc.n_frames)
    runs = []
    ref = None
    for tol in (reference_tolerance,) + tuple(tolerances):
        _, ch, _ = reference_character(
            _shot(scene, model, frames, tol, reference=ref is None), sc)
        t0 = time.perf_counter()
        u_c, rep, solver = simulate(ch)
        wall = time.perf_counter() - t0
        d = rep.as_dict()
        if ref is None:
            ref = u_c
            scale = float(np.max(np.abs(ref))) or 1.0
        err = float(np.max(np.abs(u_c - ref))) / scale
        row = {"tolerance": tol, "reference": tol == reference_tolerance,
               "ms_per_frame": 1000.0 * wall / frames,
               "ms_per_frame_median": float(np.median(d["ms_per_frame"])),
               "newton_iterations_per_frame": float(np.mean(d["newton_iterations"])),
               "max_newton_iterations": int(max(d["newton_iterations"])),
               "converged_frames": int(sum(d["converged"])), "frames": frames,
               "error": err, "max_constraint_residual": float(max(d["constraint_residual"])),
               "substeps_added": int(sum(s - 1 for s in d["substeps"])),
               "max_secondary_displacement": float(max(d["secondary_displacement"])),
               "backend": solver.backend}
        runs.append(row)
        if echo:
            echo(f"{scene:9s} {model:11s} {ch.mesh.n_vertices:6d} {ch.mesh.n_tets:6d} "
                 f"{tol:9.0e} {row['ms_per_frame']:9.1f} {row['newton_iterations_per_frame']:6.2f} "
                 f"{row['converged_frames']:4d}/{frames:<4d} {err:9.2e} "
                 f"{row['max_constraint_residual']:9.1e}")
    return {"scene": scene, "model": model, "vertices": ch.mesh.n_vertices,
            "tets": ch.mesh.n_tets, "frames": frames, "runs": runs}


def run_bench(scenes=None, models=None, frames: int = 30, out: Path = Path("bench/results"),
              reference_tolerance: float = 1e-9, echo=print) -> dict:
    """Run the benchmark and write ``bench.json`` (and ``bench.png``) under ``out``."""
    scenes = scenes or ["elephant", "fish"]
    models = models or ["arap", "neohookean"]
    if echo:
        echo("scene     model       verts   tets  tolerance  ms/frame  iters  converged     error  residual")
    cases = [bench_case(s, m, frames, reference_tolerance, echo=echo) for s in scenes for m in models]
    data = {"cases": cases, "error": "max |u_c - u_c_ref| / max |u_c_ref| over frames",
            "versions": versions()}
    out = Path(out)
    write_json_atomic(out / "bench.json", data)
    if echo:
        echo(f"wrote {out / 'bench.json'}")
    png = _plot(cases, out / "bench.png")
    if echo:
        echo(f"wrote {png}" if png else "matplotlib is not installed: no plot "
             "(pip install 'secondary[plot]')")
    return data


def _plot(cases, path: Path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(6, 4))
    for c in cases:
        runs = [r for r in c["runs"] if not r["reference"]]
        ax.loglog([max(r["error"], 1e-16) for r in runs], [r["ms_per_frame"] for r in runs],
                  "o-", label=f"{c['scene']} {c['model']}")
    ax.set_xlabel("error against converged solve (relative)")
    ax.set_ylabel("ms per frame")
    ax.set_title("secondary: speed against error (full space)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)
    return path
