"""Speed against error of the reduced subspaces on the reference scenes.

    python bench/subspace_bench.py [--scene fish] [--frames N] [--repeats 3]
                                   [--configs eig:16:100:lg ...] [--out bench/results]

Per scene: the full-space solve to convergence (Newton tolerance 1e-8 of the body's
size, no reused factorisations) is the reference, cached under ``--cache`` (default
``/tmp/secondary-subspace-bench``) so it is computed once; then every configuration:
precompute seconds (build, and load from a saved file), median and p90 ms per frame
(the reduced solve alone, and with the map to the render vertices; each frame the best
of ``--repeats`` runs), and the error on the render vertices over the whole shot,

    err = sqrt(sum_f |u_c,f - u_c,f^ref|^2 / sum_f |u_c,f^ref|^2),

its value over the first 10 frames, and the largest vertex deviation of any frame over
the render surface's bounding-box diagonal. A table on stdout, ``subspace_<scene>.json``
and (with matplotlib) ``subspace_<scene>.png`` (ms per frame against error, log-log,
with the full-space solve on it) under ``--out``.

A configuration is ``TYPE:MODES:CLUSTERS:SOLVE[:ITERATIONS]``: TYPE ``eig`` (skinning
eigenmodes, the constraint on the basis), ``eigw`` (the authors' constraint on every
weight) or ``lin`` (linear modes, every tet), SOLVE ``lg`` (local-global, Anderson-
accelerated) or ``newton``, ITERATIONS a fixed count (default: to ``--tolerance``).
Configurations slower than 50 ms a frame run once instead of ``--repeats`` times.
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy: one BLAS thread

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pipeline.config import shot_from_dict  # noqa: E402
from pipeline.refscene import read_reference_scene, reference_scene_path  # noqa: E402
from pipeline.refshot import reference_character  # noqa: E402
from secondary import Solver  # noqa: E402
from secondary.subspace import (ReducedSettings, ReducedSolver, SubspaceSpec,  # noqa: E402
                                build_subspace)
from secondary.subspace.render_map import RenderMap  # noqa: E402
from secondary.subspace.storage import load_subspace, save_subspace  # noqa: E402

#: the sweep run without --configs: sizes from the issue, both solves, linear modes
DEFAULT_CONFIGS = (
    [f"eig:{m}:{k}:lg" for m in (4, 8, 16, 32, 64) for k in (10, 100, 400)]
    + ["eig:16:100:lg:10", "eig:16:100:lg:5", "eig:16:100:newton", "eig:64:400:lg:10"]
    + ["eigw:16:100:lg", "eigw:64:400:lg"]
    + ["eig:128:400:lg", "eig:256:2000:lg"]
    + ["lin:16:0:newton", "lin:64:0:newton"]
)

#: a configuration slower than this (ms a frame) is run once
SLOW_MS = 50.0

#: Newton tolerance of the full-space reference (fraction of the body's size)
REFERENCE_TOLERANCE = 1e-8


def _character(scene_name: str, frames: int | None, newton: dict | None = None):
    path = reference_scene_path(scene_name)
    scene = read_reference_scene(path)
    n = scene.n_frames if frames is None else min(frames, scene.n_frames)
    data = {"input": str(path), "output": "unused.usdc", "frames": [0, n - 1]}
    if newton:
        data["solver"] = newton
    _, ch, _ = reference_character(shot_from_dict(data, None), scene)
    return scene, ch, n


def _key(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(repr(p).encode())
    return h.hexdigest()[:16]


def reference(scene_name: str, frames: int | None, cache: Path, echo=print):
    """(u_c (F, n, 3) of the converged full-space solve, ms per frame), cached."""
    solver_cfg = {"tolerance": REFERENCE_TOLERANCE, "max_iterations": 200,
                  "reuse_factorization": False}
    scene, ch, n = _character(scene_name, frames, solver_cfg)
    files = [scene.json_path] + [scene.json_path.parent / f
                                 for f in sorted(os.listdir(scene.json_path.parent))]
    key = _key([Path(f).read_bytes() for f in files if Path(f).is_file()], n,
               ch.settings.as_dict(), repr(ch.material))
    path = cache / f"reference_{scene_name}_{n}_{key}.npz"
    if path.is_file():
        try:
            with np.load(path) as f:
                return f["u_c"], f["ms"]
        except (OSError, ValueError, KeyError):
            echo(f"{path}: unreadable reference cache, recomputing")
    echo(f"{scene_name}: computing the full-space reference ({n} frames, tolerance "
         f"{REFERENCE_TOLERANCE:g}); cached in {path}")
    solver = Solver(ch.mesh, ch.material, ch.J, ch.settings)
    solver.reset(ch.rig_displacement(0))
    out, ms = [], []
    for i in range(n):
        u_r = ch.rig_displacement(i)
        t0 = time.perf_counter()
        res = solver.step(u_r)
        ms.append(1e3 * (time.perf_counter() - t0))
        if not res.converged:
            echo(f"  frame {i}: the reference did not converge ({res.warnings})")
        out.append(res.u_c.reshape(-1, 3))
    u_c, ms = np.array(out), np.array(ms)
    cache.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, u_c=u_c, ms=ms)
    tmp.replace(path)
    return u_c, ms


def parse_config(text: str) -> dict:
    parts = text.split(":")
    if len(parts) not in (4, 5) or parts[0] not in ("eig", "eigw", "lin") or \
            parts[3] not in ("lg", "newton"):
        raise SystemExit(f"bad configuration {text!r}: TYPE:MODES:CLUSTERS:SOLVE[:ITERATIONS] "
                         "with TYPE eig, eigw or lin, SOLVE lg or newton")
    return {"name": text, "type": "linear_modes" if parts[0] == "lin" else "skinning_eigenmodes",
            "constraint": "weights" if parts[0] == "eigw" else "basis",
            "modes": int(parts[1]), "clusters": max(int(parts[2]), 1),
            "method": "local_global" if parts[3] == "lg" else "newton",
            "iterations": int(parts[4]) if len(parts) == 5 else None}


def run_config(cfg: dict, scene, ch, n: int, ref_render: np.ndarray, repeats: int,
               tolerance: float, cache: Path) -> dict:
    spec = SubspaceSpec(type=cfg["type"], modes=cfg["modes"], clusters=cfg["clusters"],
                        constraint=cfg["constraint"])
    rs = ReducedSettings(method=cfg["method"], iterations=cfg["iterations"],
                         tolerance=tolerance,
                         cubature="clusters" if cfg["type"] == "skinning_eigenmodes"
                         else "all_tets")
    P = [scene.rig_params(i) for i in range(n)]
    U = [ch.rig_displacement(i) for i in range(n)]
    build_s, load_s = [], []
    solve_ms = np.full((repeats, n), np.inf)
    total_ms = np.full((repeats, n), np.inf)
    out = None
    file = cache / f"subspace_{cfg['name'].replace(':', '_')}.npz"
    for r in range(repeats):
        t0 = time.perf_counter()
        sub = build_subspace(ch.mesh, ch.J, ch.settings, spec, ch.material)
        solver = ReducedSolver(ch.mesh, ch.material, ch.J, ch.settings, sub, rs)
        render = RenderMap(sub, ch.embedding, np.float32)
        build_s.append(time.perf_counter() - t0)
        save_subspace(sub, file, key=cfg["name"])
        t0 = time.perf_counter()
        loaded = load_subspace(file, cfg["name"], ch.mesh)
        ReducedSolver(ch.mesh, ch.material, ch.J, ch.settings, loaded, rs)
        RenderMap(loaded, ch.embedding, np.float32)
        load_s.append(time.perf_counter() - t0)
        solver.reset(rig_params=P[0])
        frames, its, residual, converged = [], [], 0.0, 0
        for i in range(n):
            t0 = time.perf_counter()
            fr = solver.advance(rig_params=P[i])
            t1 = time.perf_counter()
            du = render(fr.z)
            t2 = time.perf_counter()
            solve_ms[r, i] = 1e3 * (t1 - t0)
            total_ms[r, i] = 1e3 * (t2 - t0)
            frames.append(du)
            its.append(fr.iterations)
            converged += fr.converged
            residual = max(residual, solver.constraint_residual(fr.z))
        out = np.array(frames, dtype=np.float64)
        if np.median(solve_ms[r]) > SLOW_MS:
            break
    # the same shot from rig displacements instead of rig parameters (one run; linear
    # modes always work from u_r)
    from_ur = solve_ms.min(axis=0)
    if sub.kron:
        solver.reset(U[0])
        from_ur = []
        for i in range(n):
            t0 = time.perf_counter()
            solver.advance(U[i])
            from_ur.append(1e3 * (time.perf_counter() - t0))
    best_solve, best_total = solve_ms.min(axis=0), total_ms.min(axis=0)
    d = out - ref_render
    ref2 = np.sum(ref_render ** 2, axis=(1, 2))
    err = float(np.sqrt(np.sum(d ** 2) / np.sum(ref2)))
    k = min(10, n)
    err10 = float(np.sqrt(np.sum(d[:k] ** 2) / max(np.sum(ref2[:k]), 1e-300)))
    return {"config": cfg["name"], "type": cfg["type"], "constraint": spec.constraint,
            "modes": cfg["modes"],
            "clusters": sub.n_clusters if sub.kron else None, "reduced_coordinates": sub.dim,
            "solve": rs.as_dict(), "precompute_s": min(build_s), "cached_precompute_s": min(load_s),
            "ms_solve_median": float(np.median(best_solve)),
            "ms_solve_p90": float(np.percentile(best_solve, 90)),
            "ms_with_map_median": float(np.median(best_total)),
            "ms_with_map_p90": float(np.percentile(best_total, 90)),
            "ms_from_rig_displacement_median": float(np.median(from_ur)),
            "iterations_mean": float(np.mean(its)), "iterations_max": int(max(its)),
            "converged_frames": int(converged), "frames": n,
            "err": err, "err_first_10_frames": err10,
            "max_deviation_over_size": float(np.max(np.linalg.norm(d, axis=2))) / ch.render_size,
            "max_constraint_residual": residual, "render_map_bytes": render.nbytes}


def full_space_row(scene_name: str, n: int, ref_ms: np.ndarray, ref_render: np.ndarray,
                   full_frames: int) -> list:
    """The reference's own timing, and the shipped full-space settings on the first frames."""
    rows = [{"config": "full space (reference, tolerance 1e-8)", "type": "full",
             "ms_solve_median": float(np.median(ref_ms)),
             "ms_solve_p90": float(np.percentile(ref_ms, 90)),
             "ms_with_map_median": float(np.median(ref_ms)),
             "ms_with_map_p90": float(np.percentile(ref_ms, 90)), "err": 0.0,
             "err_first_10_frames": 0.0, "max_deviation_over_size": 0.0, "frames": n}]
    if full_frames > 0:
        scene, ch, m = _character(scene_name, min(full_frames, n))
        solver = Solver(ch.mesh, ch.material, ch.J, ch.settings)
        solver.reset(ch.rig_displacement(0))
        ms, out = [], []
        for i in range(m):
            u_r = ch.rig_displacement(i)
            t0 = time.perf_counter()
            res = solver.step(u_r)
            du = ch.embedding @ res.u_c.reshape(-1, 3)
            ms.append(1e3 * (time.perf_counter() - t0))
            out.append(du)
        d = np.array(out) - ref_render[:m]
        err = float(np.sqrt(np.sum(d ** 2) / np.sum(ref_render[:m] ** 2)))
        rows.append({"config": f"full space (default settings, first {m} frames)",
                     "type": "full", "ms_solve_median": float(np.median(ms)),
                     "ms_solve_p90": float(np.percentile(ms, 90)),
                     "ms_with_map_median": float(np.median(ms)),
                     "ms_with_map_p90": float(np.percentile(ms, 90)), "err": err,
                     "err_first_10_frames": err, "frames": m,
                     "max_deviation_over_size": float(np.max(np.linalg.norm(d, axis=2)))
                     / ch.render_size})
    return rows


HEADER = ("config                 coords  K     pre s  cached s  solve ms (med/p90)  "
          "+map ms (med/p90)  from u_r  its    err   err10  maxdev")


def _line(r: dict) -> str:
    if r["type"] == "full":
        return (f"{r['config'][:40]:40s} {r['ms_solve_median']:8.1f} / {r['ms_solve_p90']:7.1f}"
                f"  err {r['err']:.2e}  maxdev {r['max_deviation_over_size']:.2e}")
    k = r["clusters"] if r["clusters"] is not None else "-"
    return (f"{r['config']:22s} {r['reduced_coordinates']:6d} {str(k):5s} "
            f"{r['precompute_s']:6.2f} {r['cached_precompute_s']:8.3f}  "
            f"{r['ms_solve_median']:7.2f} / {r['ms_solve_p90']:6.2f}   "
            f"{r['ms_with_map_median']:7.2f} / {r['ms_with_map_p90']:6.2f}  "
            f"{r['ms_from_rig_displacement_median']:7.2f} {r['iterations_mean']:5.1f} "
            f"{r['err']:6.3f} {r['err_first_10_frames']:6.3f} {r['max_deviation_over_size']:7.4f}")


def plot(rows: list, path: Path, title: str):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(7, 4.5))
    groups = {}
    for r in rows:
        if r["type"] == "full":
            continue
        kind = "lin" if r["type"] == "linear_modes" else \
            ("eig" if r["constraint"] == "basis" else "eigw")
        label = f"{kind} {r['solve']['method']}" + (f" K={r['clusters']}" if r["clusters"] else "")
        if r["solve"]["iterations"]:
            label += f" {r['solve']['iterations']} it"
        groups.setdefault(label, []).append(r)
    for label, rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["modes"])
        ax.loglog([r["err"] for r in rs], [r["ms_with_map_median"] for r in rs], "o-",
                  label=label, ms=4)
        for r in rs:
            ax.annotate(str(r["modes"]), (r["err"], r["ms_with_map_median"]), fontsize=6,
                        textcoords="offset points", xytext=(2, 2))
    for r, style in zip([r for r in rows if r["type"] == "full"], ("-", ":")):
        ax.axhline(r["ms_with_map_median"], color="k", lw=1.0, ls=style,
                   label=f"{r['config']} (error {r['err']:.0e})")
    ax.axvline(0.15, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("whole-shot error on the render vertices (relative L2)")
    ax.set_ylabel("ms per frame (median, with the render map)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=130)
    plt.close(fig)
    tmp.replace(path)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", action="append", help="fish, elephant, sphere (repeatable; "
                    "default fish)")
    ap.add_argument("--frames", type=int, default=None, help="first N frames (default all)")
    ap.add_argument("--configs", nargs="+", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tolerance", type=float, default=1e-6,
                    help="reduced solve tolerance (change of u_c per iteration / body size)")
    ap.add_argument("--full-frames", type=int, default=20,
                    help="frames to time the full-space solve at its default settings")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/secondary-subspace-bench"))
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = ap.parse_args(argv)
    configs = [parse_config(c) for c in (args.configs or DEFAULT_CONFIGS)]
    args.out.mkdir(parents=True, exist_ok=True)
    for scene_name in args.scene or ["fish"]:
        ref, ref_ms = reference(scene_name, args.frames, args.cache)
        scene, ch, n = _character(scene_name, args.frames)
        E = ch.embedding
        ref_render = np.stack([E @ u for u in ref])
        print(f"\n{scene_name}: {ch.mesh.n_vertices} vertices, {ch.mesh.n_tets} tets, "
              f"{E.shape[0]} render vertices, {n} frames, material {ch.material!r}, "
              f"momentum leaking {ch.settings.momentum_leaking}")
        rows = full_space_row(scene_name, n, ref_ms, ref_render, args.full_frames)
        for r in rows:
            print(_line(r), flush=True)
        print(HEADER)
        for cfg in configs:
            try:
                row = run_config(cfg, scene, ch, n, ref_render, args.repeats, args.tolerance,
                                 args.cache)
            except ValueError as err:  # e.g. more modes than the constrained space allows
                print(f"{cfg['name']:22s} skipped: {err}")
                continue
            rows.append(row)
            print(_line(row), flush=True)
        data = {"scene": scene_name, "vertices": ch.mesh.n_vertices, "tets": ch.mesh.n_tets,
                "render_vertices": int(E.shape[0]), "frames": n,
                "error": "sqrt(sum_f |u_c,f - u_c,f^ref|^2 / sum_f |u_c,f^ref|^2) on render "
                         "vertices; max_deviation_over_size: max over frames and vertices "
                         "of |u_c - u_c^ref| over the render bounding-box diagonal",
                "timing": f"each frame the best of {args.repeats} runs, one BLAS thread",
                "rows": rows}
        js = args.out / f"subspace_{scene_name}.json"
        tmp = js.with_suffix(".tmp.json")
        tmp.write_text(json.dumps(data, indent=1))
        tmp.replace(js)
        png = plot(rows, args.out / f"subspace_{scene_name}.png",
                   f"{scene_name}: reduced subspaces, speed against error")
        print(f"wrote {js}" + (f" and {png}" if png else " (no matplotlib: no plot)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
