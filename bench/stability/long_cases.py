"""The stability suite's long cases: 1000-frame shots, spins, the modulus sweep, a
teleporting USD shot and the 5x sphere, each with its pass condition.

    python bench/stability/long_cases.py [--frames 1000] [--only NAME ...]

Every case prints one row: frames, ms per frame, the largest secondary displacement
(fraction of the size), whether every frame converged, the largest constraint residual,
the interventions, and PASS or FAIL against the case's condition (in ``CASES``). Writes
``bench/results/stability_long.json``. The fast versions of these cases are
``tests/stability/``; this is what to run after a change to the solver's numerics.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from secondary.newton import NewtonSettings  # noqa: E402
from secondary.solver import Solver, SolverSettings  # noqa: E402
from pipeline.demo.bars import Bar, affine, material, rotation, wave  # noqa: E402


def _solve(bar, m, frames, rig, **settings):
    inversion = type(m).__name__ == "StableNeoHookean"
    s = Solver(bar.mesh, m, bar.J, SolverSettings(
        time_step=1 / 24, newton=NewtonSettings(inversion_aware=inversion), **settings))
    s.reset(rig(0))
    t0 = time.perf_counter()
    res, energy = [], []
    for f in range(frames):
        res.append(s.step(rig(f)))
        energy.append(0.5 * s.v @ (s.M @ s.v) + s.elastic.energy(bar.mesh.X.ravel() + s.u))
    ms = 1000 * (time.perf_counter() - t0) / frames
    return res, np.array(energy), ms


def _row(res, ms, ok, energy=None):
    iv = sorted({k for r in res for k in r.interventions})
    return {"frames": len(res), "ms_per_frame": round(ms, 1),
            "max_displacement": float(max(r.secondary_displacement for r in res)),
            "converged": all(r.converged for r in res),
            "max_residual": float(max(r.constraint_residual for r in res)),
            "finite": all(bool(np.all(np.isfinite(r.u_c))) for r in res),
            "interventions": iv, "pass": bool(ok)}


def long_swing(model, integrator, frames):
    """1000 frames of a 1 s sinusoidal swing: finite, converged, residual < 1e-8, the
    energy of the last half below 1.2x the largest of frames 100-500."""
    bar = Bar()
    rig = lambda f: bar.rig(affine(), affine(t=(0, 0.3 * np.sin(2 * np.pi * f / 24), 0)))  # noqa: E731
    res, E, ms = _solve(bar, material(model, 1e5, 0.4), frames, rig, integrator=integrator,
                        mass_damping=0.5)
    half = frames // 2
    ok = (all(r.converged for r in res) and E[half:].max() <= 1.2 * E[100:half].max()
          and max(r.constraint_residual for r in res) < 1e-8)
    return _row(res, ms, ok)


def spin(model, degrees, frames=48):
    """A thick bar turned by ``degrees`` a frame about its centre (leaking on): finite,
    converged (or reported), no rig cut, motion below the size."""
    bar = Bar(cells=(6, 3, 3), width=0.6)
    c = np.array([1.5, 0.0, 0.0])

    def rig(f):
        R = rotation([0, 0, 1], np.radians(degrees) * f)
        return bar.rig(affine(R, c - R @ c), affine(R, c - R @ c))

    res, _, ms = _solve(bar, material(model, 1e5, 0.4), frames, rig, momentum_leaking=True,
                        rest_shape="rig")
    ok = (all(np.all(np.isfinite(r.u_c)) for r in res)
          and all(r.converged or "unconverged" in r.interventions for r in res)
          and not any("rig_cut" in r.interventions for r in res)
          and max(r.secondary_displacement for r in res) < 1.0)
    return _row(res, ms, ok)


def modulus(model, E, frames=48):
    """The thick bar's jerk and stop at E Pa (leaking on, rig shape): finite, converged,
    residual < 1e-8, motion below a quarter of the size."""
    bar = Bar(cells=(6, 3, 3), width=0.6)
    res, _, ms = _solve(bar, material(model, E, 0.4), frames, lambda f: wave(bar, f),
                        momentum_leaking=True, rest_shape="rig")
    ok = (all(r.converged for r in res) and max(r.constraint_residual for r in res) < 1e-8
          and max(r.secondary_displacement for r in res) < 0.25)
    return _row(res, ms, ok)


def teleporting_demo(frames=48, at=24):
    """The demo character (voxel resolution 14) with its root joint teleported by 10 body
    sizes at frame 24: exit 0, ``rig_cut`` at frame 24 only, every frame converged."""
    import yaml

    from pipeline.cli import main
    from pipeline.demo.shot import build_teleported_demo_cache

    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        prim = build_teleported_demo_cache(d / "anim.usdc", frames=frames, at=at)
        shot = d / "shot.yaml"
        shot.write_text(yaml.safe_dump({
            "input": "anim.usdc", "output": "out.usdc",
            "characters": [{"prim": prim, "material": {"youngs_modulus": 2.0e4,
                                                       "poisson_ratio": 0.45},
                            "sim_mesh": {"type": "voxel", "resolution": 14}}]}))
        t0 = time.perf_counter()
        code = main(["run", str(shot)])
        ms = 1000 * (time.perf_counter() - t0) / frames
        rep = json.loads((d / "out.usdc.report.json").read_text())["characters"][0]
    cut = [i for i, iv in enumerate(rep["interventions"]) if "rig_cut" in iv]
    ok = code == 0 and cut == [at - 1] and all(rep["converged"])
    return {"frames": frames, "ms_per_frame": round(ms, 1),
            "max_displacement": max(rep["secondary_displacement"]),
            "converged": all(rep["converged"]), "max_residual": max(rep["constraint_residual"]),
            "finite": True, "interventions": sorted({k for iv in rep["interventions"] for k in iv}),
            "pass": ok}


def sphere_5x():
    """The reference sphere with 5 times its animation: every frame converged in one
    substep, no intervention."""
    from pipeline.config.shot import MaterialConfig
    from pipeline.reference.scene import read_reference_scene
    from pipeline.physics.material import make_material
    from secondary.tetmesh import TetMesh
    from pipeline.reference.scene import assets_dir

    scene = read_reference_scene(assets_dir() / "complementary-dynamics-cpp" / "sphere"
                                 / "sphere.json")
    m = make_material(MaterialConfig(model=scene.model, youngs_modulus=scene.youngs_modulus,
                                     poisson_ratio=scene.poisson_ratio), arap_modulus="lambda")
    s = Solver(TetMesh(scene.X, scene.T), m, scene.J,
               SolverSettings(time_step=scene.dt, momentum_leaking=True))
    s.reset(5 * scene.rig_displacement(0))
    t0 = time.perf_counter()
    res = [s.step(5 * scene.rig_displacement(f)) for f in range(scene.n_frames)]
    ms = 1000 * (time.perf_counter() - t0) / len(res)
    ok = all(r.converged and r.substeps == 1 and not r.interventions for r in res)
    return _row(res, ms, ok)


def cases(frames):
    out = {}
    for model in ("arap", "corotated", "neohookean"):
        for integrator in ("backward_euler", "bdf2"):
            out[f"swing {frames} frames, {model}, {integrator}"] = (
                lambda m=model, i=integrator: long_swing(m, i, frames))
    for model in ("arap", "neohookean"):
        for deg in (90, 180):
            out[f"spin {deg} deg/frame, {model}"] = lambda m=model, d=deg: spin(m, d)
    for model in ("arap", "corotated", "neohookean"):
        for E in (10.0, 1e3, 1e5, 1e7, 1e9):
            out[f"E = {E:g} Pa, {model}"] = lambda m=model, e=E: modulus(m, e)
    out["teleporting demo shot"] = teleporting_demo
    out["sphere, 5x animation"] = sphere_5x
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000, help="frames of the swing cases")
    ap.add_argument("--only", nargs="*", default=None, help="run cases whose name contains these")
    args = ap.parse_args()
    results = {}
    print("| case | frames | ms/frame | max disp. | converged | max residual | interventions | |")
    print("|---|---|---|---|---|---|---|---|")
    for name, run in cases(args.frames).items():
        if args.only and not any(k in name for k in args.only):
            continue
        r = run()
        results[name] = r
        print(f"| {name} | {r['frames']} | {r['ms_per_frame']:.1f} | {r['max_displacement']:.3g} "
              f"| {r['converged']} | {r['max_residual']:.1e} | {', '.join(r['interventions']) or '-'} "
              f"| {'PASS' if r['pass'] else 'FAIL'} |", flush=True)
    out = REPO / "bench" / "results" / "stability_long.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"\n{sum(r['pass'] for r in results.values())} of {len(results)} passed; wrote {out}")
    return 0 if all(r["pass"] for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
