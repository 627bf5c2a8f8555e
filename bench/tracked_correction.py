"""The reduced solve corrected by a full-space solve every frame, from the reduced state.

    OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 PYTHONPATH=. python3 bench/tracked_correction.py \\
        [--frames 180] [--modes 16] [--clusters 100] [--full-modes 8] [--out DIR]
        (--iterations K | --tolerance T | --check-every N | --oracle-every N) [--own-start]

A measurement of issue 17's correction curve on the reference fish, not a shipped mode.
Each frame the reduced solve (skinning eigenmodes with cluster cubature) advances from
its state; a full-space :class:`secondary.Solver`, which keeps its own full history,
then solves the same frame with Newton started from the reduced answer ``B z`` (with
``--own-start`` from its own last ``u_c``, as the full solve does; with ``--continuation``
from its own last ``u_c`` plus the reduced solve's change over the frame), capped at
``--iterations`` Newton iterations or run to ``--tolerance`` (of the body's size); the
reduced state is moved to the full answer's projection (``z = B^T M u_c``). The start and
the cap are set by wrapping ``secondary.solver.newton`` here. ``--check-every N`` runs
the shipped check instead (``subspace: {check_every: N, check_correct: true}``).
``--oracle-every N`` is the issue's "plain re-synchronisation", which no shot can run:
every N-th frame the written answer is the converged reference's and the reduced state
is moved to the projections of the reference's last two frames (position and velocity);
the reduced solve alone in between.

Prints one JSON line: ms per frame (median, mean: the reduced solve, the correction and
the projection), the errors of the render vertices against the converged reference
(``secondary bench``'s definition; the reference is solved and cached in ``DIR/cache``
as the bench does), after 10 frames, over frames 0-94 and over the shot, the Newton
iterations and factorisations of the corrections (null with ``--check-every``, whose
full frames are not counted), and the frames whose error passes 1e-3.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import secondary.solver as solver_module  # noqa: E402
from pipeline.bench.cases import scene_cases  # noqa: E402
from pipeline.bench.full import reference_solve  # noqa: E402
from pipeline.bench.measures import render_error  # noqa: E402
from pipeline.bench.subspace import Configuration, reduced_settings  # noqa: E402
from secondary.newton import newton as plain_newton  # noqa: E402
from secondary.subspace import build_subspace  # noqa: E402
from secondary.subspace.anatomy import projected_coordinates, set_projected_state  # noqa: E402
from secondary.subspace.full_check import CheckedReducedSolver, FullCheck  # noqa: E402
from secondary.subspace.reduced_solver import ReducedSolver  # noqa: E402


class Override:
    """What the wrapped Newton of the correction uses: its start, cap and tolerance."""

    start = None
    settings = None
    solves = []


def _newton(problem, x0, kkt, size, settings):
    if Override.settings is None:
        return plain_newton(problem, x0, kkt, size, settings)
    x0 = x0 if Override.start is None else Override.start
    res = plain_newton(problem, x0, kkt, size, Override.settings(settings))
    Override.solves.append((res.iterations, res.factorizations, res.converged))
    res.converged = True  # a capped correction is taken as it is (no substep retry)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=180)
    ap.add_argument("--modes", type=int, default=16)
    ap.add_argument("--clusters", type=int, default=100)
    ap.add_argument("--full-modes", type=int, default=8)
    ap.add_argument("--out", default="bench/results")
    how = ap.add_mutually_exclusive_group(required=True)
    how.add_argument("--iterations", type=int)
    how.add_argument("--tolerance", type=float)
    how.add_argument("--check-every", type=int)
    how.add_argument("--oracle-every", type=int,
                     help="every N frames the reduced state is set to the projection of "
                          "the reference's (an oracle: the issue's re-synchronisation)")
    start = ap.add_mutually_exclusive_group()
    start.add_argument("--own-start", action="store_true")
    start.add_argument("--continuation", action="store_true")
    args = ap.parse_args(argv)

    case = scene_cases("fish", args.frames)[0]
    ch = case.character
    ref = reference_solve(case, 1e-9, Path(args.out) / "cache")["u_c"]
    E = ch.embedding
    ref_render = np.array([E @ u for u in ref])
    cfg = Configuration("skinning_eigenmodes", args.modes, args.clusters,
                        full_modes=args.full_modes)
    sub = build_subspace(ch.mesh, ch.J, ch.settings, cfg.spec(), ch.material)
    check = FullCheck(every=args.check_every or 0, correct=True)
    red = CheckedReducedSolver(ch.mesh, ch.material, ch.J, ch.settings, sub,
                               reduced_settings(case, cfg), check)
    full = red.full
    if args.iterations is not None:
        Override.settings = lambda s: replace(s, max_iterations=args.iterations)
    elif args.tolerance is not None:
        Override.settings = lambda s: replace(s, tolerance=args.tolerance)
    solver_module.newton = _newton
    P = case.rig_params
    red.reset(rig_params=P[0])
    full.reset(rig_params=P[0])
    h = ch.settings.time_step
    ms, out = [], []
    for i in range(args.frames):
        t0 = time.perf_counter()
        if args.oracle_every:
            z_n, terms_n = red.energy.Z.ravel().copy(), red._terms
            fr = ReducedSolver.advance(red, rig_params=P[i])
            u_c = red.subspace.displacement(fr.z)
            if (i + 1) % args.oracle_every == 0 and i >= 1:
                u_c = ref[i]
                terms_p = red._rig(None, P[i - 1])
                set_projected_state(red, projected_coordinates(red, ref[i - 1]),
                                    projected_coordinates(red, ref[i]), terms_p,
                                    red._terms, h)
        elif args.check_every:
            fr = red.advance(rig_params=P[i])
            u_c = red.subspace.displacement(fr.z)
        else:
            z_n, terms_n = red.energy.Z.ravel().copy(), red._terms
            fr = ReducedSolver.advance(red, rig_params=P[i])
            if args.own_start:
                Override.start = None
            elif args.continuation:  # the full answer before plus the reduced change
                Override.start = full.u_c + red.subspace.displacement(fr.z - z_n)
            else:
                Override.start = red.subspace.displacement(fr.z)
            u_c = full.step(rig_params=P[i]).u_c
            set_projected_state(red, z_n, projected_coordinates(red, u_c), terms_n,
                                red._terms, h)
        ms.append(1e3 * (time.perf_counter() - t0))
        out.append(E @ u_c.reshape(-1, 3))
    out = np.array(out)
    err = render_error(out, ref_render, 1.0)
    d = out - ref_render
    per = np.sqrt(np.sum(d * d, axis=(1, 2)) / np.maximum(np.sum(ref_render ** 2, axis=(1, 2)),
                                                         np.finfo(float).tiny))
    k = min(95, args.frames)
    early = float(np.sqrt(np.sum(d[:k] ** 2) / np.sum(ref_render[:k] ** 2)))
    solves = Override.solves
    print(json.dumps({
        "frames": args.frames, "subspace": cfg.name, "iterations": args.iterations,
        "tolerance": args.tolerance, "check_every": args.check_every,
        "oracle_every": args.oracle_every,
        "own_start": args.own_start, "continuation": args.continuation,
        "ms_median": float(np.median(ms)), "ms_mean": float(np.mean(ms)),
        "err": err["err"], "err_first_10_frames": err["err_first_10_frames"],
        "err_frames_0_94": early,
        # the corrections' Newton solves (None with --check-every: not counted there)
        "newton_iterations": float(np.mean([s[0] for s in solves])) if solves else None,
        "factorizations": int(sum(s[1] for s in solves)) if solves else None,
        "unconverged": int(sum(not s[2] for s in solves)) if solves else None,
        "first_frames_over_1e-3": [[i, round(float(x), 4)] for i, x in enumerate(per)
                                   if x > 1e-3][:8]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
