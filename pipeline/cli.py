"""The ``secondary`` command line.

Exit codes: 0 success, 1 a comparison or check that failed, 2 bad input or config (the
message names the file and the key or prim), 3 a numerical failure that could not be
recovered.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from .config import TET_MODELS
from .errors import CheckFailed, SecondaryError
from .refscene import REFERENCE_SCENES

__all__ = ["main"]


class Progress:
    """A progress bar on stderr: redrawn in place on a terminal, a line every 10% in logs."""

    def __init__(self, label: str, stream=None):
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.t0 = time.perf_counter()
        self._last_decile = -1

    def __call__(self, done: int, total: int) -> None:
        elapsed = time.perf_counter() - self.t0
        frac = done / max(total, 1)
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        text = (f"{self.label} {done}/{total} frames {elapsed:6.1f}s"
                f" ({1000 * elapsed / max(done, 1):.0f} ms/frame, {eta:.0f}s left)")
        if self.tty:
            bar = "#" * int(30 * frac)
            self.stream.write(f"\r[{bar:<30}] {text}")
            if done == total:
                self.stream.write("\n")
        else:
            decile = int(10 * frac)
            if decile != self._last_decile or done == total:
                self.stream.write(text + "\n")
                self._last_decile = decile
        self.stream.flush()


def _frames(text: str):
    try:
        a, b = text.split(":")
        first, last = float(a), float(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST, got {text!r}") from None
    if first > last:
        raise argparse.ArgumentTypeError(f"first frame {first:g} is after last {last:g}")
    return (first, last)


def _summarise(report: dict) -> str:
    lines = [f"wrote {report['output']}"]
    for c in report["characters"]:
        ms = c["ms_per_frame"]
        it = c["newton_iterations"]
        lines.append(
            f"  {c['prim']}: {len(ms)} frames, {sum(ms) / max(len(ms), 1):.1f} ms/frame, "
            f"{sum(it) / max(len(it), 1):.1f} Newton iterations/frame, "
            f"max residual {max(c['constraint_residual'], default=0):.2e}, "
            f"max secondary {max(c['secondary_displacement'], default=0):.3%} of size, "
            f"{len(c['warnings'])} warning(s)")
        unconverged = sum(1 for ok in c.get("converged", []) if not ok)
        if unconverged:
            lines.append(f"    {unconverged} frame(s) did not converge: their last iterate "
                         "was kept (see the warnings)")
        for w in c["warnings"][:10]:
            lines.append(f"    warning: {w}")
        if len(c["warnings"]) > 10:
            lines.append(f"    ... {len(c['warnings']) - 10} more in the report")
    return "\n".join(lines)


def cmd_run(args) -> int:
    from .config import load_shot
    from .run import run_shot

    shot = load_shot(args.shot).with_overrides(frames=args.frames, output=args.out)
    report = run_shot(shot, progress_factory=None if args.quiet else Progress)
    print(_summarise(report))
    return 0


def cmd_check(args) -> int:
    from .check import check_shot

    for line in check_shot(args.shot):
        print(line)
    return 0


def cmd_demo(args) -> int:
    from .demo_shot import run_demo

    report = run_demo(Path(args.out), progress_factory=None if args.quiet else Progress)
    print(_summarise(report))
    return 0


def cmd_compare(args) -> int:
    from .compare import compare_caches

    result = compare_caches(args.a, args.b, prims=args.prim)
    for line in result.lines():
        print(line)
    if args.tol is not None and result.max_deviation > args.tol:
        raise CheckFailed(f"largest deviation {result.max_deviation:.6g} is above the "
                          f"tolerance {args.tol:g}")
    return 0


def cmd_bench(args) -> int:
    from .bench import run_bench

    run_bench(scenes=args.scene, models=args.model, frames=args.frames, out=Path(args.out),
              reference_tolerance=args.reference_tolerance, echo=print)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="secondary",
        description="Physics-based secondary motion (Complementary Dynamics) for rig "
                    "animation caches.")
    p.add_argument("-v", "--verbose", action="store_true", help="log solver details")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="simulate one shot and write its augmented cache and report")
    r.add_argument("shot", help="shot config (YAML)")
    r.add_argument("--frames", type=_frames, help="frame range FIRST:LAST (default: the config's)")
    r.add_argument("--out", help="output cache (default: the config's 'output')")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    c = sub.add_parser("check", help="validate a shot config and its inputs without simulating")
    c.add_argument("shot")
    c.set_defaults(func=cmd_check)

    d = sub.add_parser("demo", help="build the bundled demo shot and run it")
    d.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    d.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=cmd_demo)

    m = sub.add_parser("compare", help="per-frame deviation between two caches")
    m.add_argument("a")
    m.add_argument("b")
    m.add_argument("--tol", type=float, help="exit 1 if the largest deviation is above this "
                                             "(stage units)")
    m.add_argument("--prim", action="append", help="compare only this mesh prim (repeatable)")
    m.set_defaults(func=cmd_compare)

    b = sub.add_parser("bench", help="speed against error on the reference scenes: a table, "
                                     "a JSON file and a plot")
    b.add_argument("--scene", action="append", choices=list(REFERENCE_SCENES),
                   help="scene (repeatable; default: elephant and fish)")
    b.add_argument("--model", action="append",
                   choices=list(TET_MODELS),
                   help="material model (repeatable; default: arap and neohookean)")
    b.add_argument("--frames", type=int, default=30, help="frames per scene (default 30)")
    b.add_argument("--reference-tolerance", type=float, default=1e-9,
                   help="Newton tolerance of the converged reference solve")
    b.add_argument("--out", default="bench/results", help="folder for the JSON and the plot")
    b.set_defaults(func=cmd_bench)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except SecondaryError as err:
        print(f"secondary {args.command}: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("interrupted: nothing was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
