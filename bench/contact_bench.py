"""Contact's cost: a shot with its ``contact`` and the same shot without it.

    python3 bench/contact_bench.py shots/demo_contact.yaml --frames 10:30 [--json out.json]
        [--ipc-threads 1] [--rounds 3]

Runs both through the shot runner (``secondary run``'s path; the shot without contact
once first, unmeasured: a process's first solve pays one-time costs) and prints ms per
frame with and without contact, their ratio, and the time in contact split into broad
phase, CCD and barrier (from each report's per-frame ``contact`` lists): the rows of
``secondary bench SHOT`` (:mod:`pipeline.bench.contact`). ``cpu_ms_per_frame``
is the whole run's process CPU time over its frames (setup and writing included): on a
machine shared with other work it moves far less than the wall times do, and with
the toolkit on one thread (as contact always runs it: on more its results change from
run to run in the last bits; ``--ipc-threads N`` measures N all the same) it counts one
thread's work.

``--rounds N`` repeats the pair N times in one process and adds, after the rounds' rows,
the median of the rounds' ratios, the pooled ratio (the median frame with contact
over the median frame without) and the best ratio (the fastest frame with contact over
the fastest without): the frame without contact is the same solve in every round, so
its spread is the machine's, and a ratio over the median or the best of its runs moves
less than one round's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.bench.contact import contact_rows  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("shot")
    ap.add_argument("--frames", default=None, help="A:B")
    ap.add_argument("--json", default=None)
    ap.add_argument("--ipc-threads", type=int, default=None)
    ap.add_argument("--rounds", type=int, default=1)
    a = ap.parse_args(argv)
    if a.ipc_threads:  # contact runs the toolkit on deps.THREADS (1: reproducible bits)
        import ipctk
        import secondary.contact.deps as deps
        deps.THREADS = a.ipc_threads
        ipctk.set_num_threads(a.ipc_threads)
    span = None if a.frames is None else tuple(float(x) for x in a.frames.split(":"))
    rounds = []
    for _ in range(max(1, a.rounds)):
        out = contact_rows(a.shot, span)
        if out is None:
            print(f"{a.shot}: no contact key: nothing to compare", file=sys.stderr)
            return 2
        out["without"], out["with"] = out["without"][0], out["with"][0]
        for name in ("without", "with"):
            print(name, json.dumps(out[name]))
        print(f"ratio {out['ratio']:.2f} cpu_ratio {out['cpu_ratio']:.2f}", flush=True)
        rounds.append(out)
    if len(rounds) > 1:
        out = {"rounds": rounds, **_pooled(rounds)}
        print(f"{len(rounds)} rounds: ratio median {out['ratio_median']:.2f} "
              f"(from {min(r['ratio'] for r in rounds):.2f} to "
              f"{max(r['ratio'] for r in rounds):.2f}), pooled {out['ratio_pooled']:.2f} "
              f"({out['with_ms_median']:.1f} against {out['without_ms_median']:.1f} ms a "
              f"frame), cpu pooled {out['cpu_ratio_pooled']:.2f}, best {out['ratio_best']:.2f} "
              f"({out['with_ms_best']:.1f} against {out['without_ms_best']:.1f})")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


def _pooled(rounds: list) -> dict:
    """The rounds' median ratio, and the ratio of the median frames (wall and CPU)."""
    import numpy as np
    med = {f"{k}_{m}": float(np.median([r[k][m] for r in rounds]))
           for k in ("with", "without") for m in ("ms_per_frame", "cpu_ms_per_frame")}
    return {"ratio_median": float(np.median([r["ratio"] for r in rounds])),
            "with_ms_median": med["with_ms_per_frame"],
            "without_ms_median": med["without_ms_per_frame"],
            "ratio_pooled": med["with_ms_per_frame"] / med["without_ms_per_frame"],
            "cpu_ratio_pooled": med["with_cpu_ms_per_frame"] / med["without_cpu_ms_per_frame"],
            **_best(rounds)}


def _best(rounds: list) -> dict:
    """The fastest frame with contact over the fastest without, each the best of the
    rounds: a shared machine only ever slows a run down, so each best is the nearest to
    the machine's own speed."""
    best = {k: min(r[k]["ms_per_frame"] for r in rounds) for k in ("with", "without")}
    return {"with_ms_best": best["with"], "without_ms_best": best["without"],
            "ratio_best": best["with"] / best["without"]}


if __name__ == "__main__":
    raise SystemExit(main())
