"""Contact's cost in ``secondary bench SHOT``: a shot with ``contact`` run as ``secondary
run`` runs it, with its contact and without, over the bench's frames (docs/cli.md).

The full-space rows measure the shot's own solve, contact included, against a reference
that converges the same physics (the subspace rows: the reduced solve, without contact,
against that reference); these rows say what turning contact on costs. The shot without
contact runs first, once, unmeasured: a process's first solve pays one-time costs (the
compiled kernels' loading: 0.85 s on the contact demo's first frame against 0.07 s run
again) that would otherwise be charged to whichever run came first.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..config.shot import ShotConfig, load_shot
from ..shot.run import run_shot

__all__ = ["has_contact", "contact_rows", "CONTACT_HEADER", "contact_line"]

CONTACT_HEADER = ("  contact (the shot as secondary run runs it)     ms/frame  cpu ms  "
                  "ratio  in contact  broad  ccd  barrier  cuts  pairs")


def has_contact(shot: ShotConfig) -> bool:
    return shot.defaults.contact is not None or any(c.contact is not None
                                                    for c in shot.characters)


def _without(shot: ShotConfig) -> ShotConfig:
    chars = tuple(replace(c, contact=None) for c in shot.characters)
    return replace(shot, characters=chars, defaults=replace(shot.defaults, contact=None))


def _row(rep: dict, cpu: float) -> list:
    rows = []
    for c in rep["characters"]:
        n = len(c["ms_per_frame"])
        row = {"character": c["prim"], "frames": n,
               "ms_per_frame": float(np.mean(c["ms_per_frame"])),
               "cpu_ms_per_frame": 1e3 * cpu / max(n, 1),
               "newton_iterations": float(np.mean(c["newton_iterations"]))}
        k = c.get("contact")
        if k:
            for part in ("ms", "broad_phase_ms", "ccd_ms", "barrier_ms"):
                row[f"contact_{part}"] = float(np.mean(k[part]))
            row["ccd_cuts"] = int(sum(k["ccd_cuts"]))
            row["active_pairs_max"] = int(max(k["active_pairs"]))
        rows.append(row)
    return rows


def contact_rows(path, span: tuple | None) -> dict | None:
    """``{"frames", "with", "without", "ratio", "cpu_ratio"}`` for a shot file with
    ``contact`` over ``span`` (first, last frame; None: the shot's), else None. ``with``
    and ``without`` list a row per character; the ratios are of the first character's."""
    shot = load_shot(path)
    if not has_contact(shot):
        return None
    shot = shot.with_overrides(frames=span) if span is not None else shot
    out = {"frames": None if span is None else [float(span[0]), float(span[1])]}
    with tempfile.TemporaryDirectory(prefix="secondary-bench-contact-") as tmp:
        warm = span if span is None else (span[0], min(span[0] + 2, span[1]))
        run_shot(_without(shot).with_overrides(frames=warm, output=Path(tmp) / "warm.usdc"))
        for name, s in (("without", _without(shot)), ("with", shot)):
            cpu = time.process_time()
            rep = run_shot(s.with_overrides(output=Path(tmp) / f"{name}.usdc"))
            out[name] = _row(rep, time.process_time() - cpu)
    w, wo = out["with"][0], out["without"][0]
    out["ratio"] = w["ms_per_frame"] / wo["ms_per_frame"]
    out["cpu_ratio"] = w["cpu_ms_per_frame"] / wo["cpu_ms_per_frame"]
    return out


def contact_line(name: str, row: dict, ratio: str = "") -> str:
    """One printed row (``name``: with or without; ``ratio``: printed on ``with``)."""
    line = f"  {row['character'] + ' ' + name:46s} {row['ms_per_frame']:9.1f} " \
           f"{row['cpu_ms_per_frame']:7.1f} {ratio:>6s}"
    if "contact_ms" in row:
        line += (f" {row['contact_ms']:11.1f} {row['contact_broad_phase_ms']:6.1f} "
                 f"{row['contact_ccd_ms']:4.0f} {row['contact_barrier_ms']:8.1f} "
                 f"{row['ccd_cuts']:5d} {row['active_pairs_max']:6d}")
    return line
