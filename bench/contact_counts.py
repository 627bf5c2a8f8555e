"""Contact's work counted, not timed: what the toolkit and Newton did on a shot.

    python3 bench/contact_counts.py shots/demo_contact.yaml [--frames A:B]
        [--impact 22:33] [--json out.json] [--nudge K]

On a machine shared with other work the same run's time varies by 20% to 40% between
runs, far more than most changes to contact's solve; the counts do not vary at all. This
runs the shot once (the toolkit on one thread) and prints, split between the frames of
``--impact`` (report indices, the demo's ear landing on its head) and the others:

- the toolkit's broad phases by who asked (the exclusion rule at the rig pose, the kept
  candidate list's rebuilds, the line search's CCD pieces, Newton's start check and its
  fallback from the rig pose), each about 6 ms on the demo's surface;
- the CCD's path bounds, their pieces and the candidates of those pieces (the narrow
  phases' input), and the distance passes over them;
- Newton iterations, CHOLMOD factorisations (a failed exact attempt counts);
- a digest of every frame's secondary motion ``u_c`` (the same digest: the same bits
  of the written points).

The impact frames' counts are chaotic in the last bits: a change that moves any CCD
bound or barrier sum by an ulp sends Newton down another path there, and the counts move
with it whatever the change is worth (on the demo, the contact distance times
``1 + K * 1e-9`` for K = 0 to 4 gives 246 to 287 impact-frame iterations). ``--nudge K``
multiplies every character's contact ``distance`` by ``1 + K * 1e-9`` (a change far
below any effect but that one): the counts of ``--nudge 0`` to ``--nudge N`` give the
spread a change must beat, and a change that moves the bits is compared over such a
set, not on one run.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import traceback
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ORIGINS = (("_exclude", "exclusion"), ("_build", "cache_rebuild"), ("_continues", "start_check"),
           ("feasible_start", "start_fallback"), ("_path_bound", "line_search"))


def _origin(names) -> str:
    for fn, name in ORIGINS:
        if fn in names:
            return name
    return "other"


def _instrument(counts: Counter, frame: list, impact: tuple, digest):
    """Wrap the toolkit's entry points the contact module calls (in place)."""
    import secondary.contact.candidate_cache as cc
    import secondary.contact.pairs as pairs
    import secondary.contact.potential as pot
    import secondary.contact.steps as steps
    import secondary.linsolve as linsolve

    def part():
        return "impact" if impact[0] <= frame[0] <= impact[1] else "other"

    candidates = pairs.candidates

    def counted_candidates(*a, **k):
        names = [f.name for f in traceback.extract_stack(limit=8)]
        counts[(part(), "broad_phase", _origin(names))] += 1
        return candidates(*a, **k)
    for module in (pairs, cc, pot):
        module.candidates = counted_candidates

    nearest = steps.CollisionFreeSteps._nearest

    def counted_nearest(self, cand, V0, reach):
        counts[(part(), "narrow", "distance_passes")] += 1
        return nearest(self, cand, V0, reach)
    steps.CollisionFreeSteps._nearest = counted_nearest

    path_bound = steps.CollisionFreeSteps._path_bound

    def counted_path_bound(self, V0, V1, pieces, *a, **k):
        counts[(part(), "narrow", "path_bounds")] += 1
        out = path_bound(self, V0, V1, pieces, *a, **k)
        counts[(part(), "narrow", "pieces")] += len(pieces)
        counts[(part(), "narrow", "piece_candidates")] += sum(len(p[2]) for p in pieces)
        return out
    steps.CollisionFreeSteps._path_bound = counted_path_bound

    import secondary.solver as solver
    step = solver.Solver.step

    def counted_step(self, *a, **k):
        frame[0] += 1  # the report's frame index (substeps and retries within it)
        out = step(self, *a, **k)
        digest.update(np.ascontiguousarray(out.u_c).tobytes())
        return out
    solver.Solver.step = counted_step

    factor = linsolve.CholmodSolver.factor

    def counted_factor(self, *a, **k):
        counts[(part(), "newton", "cholmod_factorisations")] += 1
        return factor(self, *a, **k)
    linsolve.CholmodSolver.factor = counted_factor


def _nudged(shot, k: float):
    """``shot`` with every contact ``distance`` times ``1 + k * 1e-9`` (each must be
    given: the default is the body's, known only once it is built); unchanged for
    ``k = 0``."""
    if not k:
        return shot

    def nudge(contact):
        if contact is None:
            return None
        if contact.distance is None:
            raise SystemExit("--nudge needs an explicit contact distance in the shot")
        return replace(contact, distance=contact.distance * (1.0 + k * 1e-9))
    chars = tuple(replace(c, contact=nudge(c.contact)) for c in shot.characters)
    return replace(shot, characters=chars,
                   defaults=replace(shot.defaults, contact=nudge(shot.defaults.contact)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("shot")
    ap.add_argument("--frames", default=None, help="A:B")
    ap.add_argument("--impact", default="22:33", help="report indices A:B (inclusive)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--nudge", type=float, default=0.0,
                    help="contact distance times 1 + K * 1e-9 (the spread of the counts)")
    a = ap.parse_args(argv)
    import ipctk
    ipctk.set_num_threads(1)
    from pipeline.config.shot import load_shot
    from pipeline.shot.run import run_shot
    counts, frame, digest = Counter(), [-1], hashlib.sha256()
    impact = tuple(int(x) for x in a.impact.split(":"))
    _instrument(counts, frame, impact, digest)
    shot = _nudged(load_shot(a.shot), a.nudge)
    frames = None if a.frames is None else tuple(float(x) for x in a.frames.split(":"))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "counted.usdc"
        rep = run_shot(shot.with_overrides(frames=frames, output=out))
    c = rep["characters"][0]
    iters = np.asarray(c["newton_iterations"])
    idx = np.arange(len(iters))
    hit = (idx >= impact[0]) & (idx <= impact[1])
    for part, mask in (("impact", hit), ("other", ~hit)):
        counts[(part, "newton", "iterations")] = int(iters[mask].sum())
        counts[(part, "newton", "frames")] = int(mask.sum())
    table = {" ".join(k): v for k, v in sorted(counts.items())}
    table["secondary_motion_digest"] = digest.hexdigest()[:16]
    for k, v in table.items():
        print(f"{k:45s} {v}")
    if a.json:
        Path(a.json).write_text(json.dumps(table, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
