"""Contact's cost: a shot with its ``contact`` and the same shot without it.

    python3 bench/contact_bench.py shots/demo_contact.yaml --frames 10:30 [--json out.json]
        [--ipc-threads 1]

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
    a = ap.parse_args(argv)
    if a.ipc_threads:  # contact runs the toolkit on deps.THREADS (1: reproducible bits)
        import ipctk
        import secondary.contact.deps as deps
        deps.THREADS = a.ipc_threads
        ipctk.set_num_threads(a.ipc_threads)
    span = None if a.frames is None else tuple(float(x) for x in a.frames.split(":"))
    out = contact_rows(a.shot, span)
    if out is None:
        print(f"{a.shot}: no contact key: nothing to compare", file=sys.stderr)
        return 2
    out["without"], out["with"] = out["without"][0], out["with"][0]
    for name in ("without", "with"):
        print(name, json.dumps(out[name]))
    print(f"ratio {out['ratio']:.2f} cpu_ratio {out['cpu_ratio']:.2f}")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
