"""The ``secondary`` command line.

Exit codes (every one with its meaning: docs/cli.md): 0 success, 1 a failed comparison
or check, 2 bad input, 3 an unrecoverable numerical failure, 130 Ctrl-C, 143 SIGTERM.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from .config.shot import TET_MODELS
from .errors import CheckFailed, SecondaryError
from .progress import FrameProgress as Progress
from .reference.scene import REFERENCE_SCENES
from .output.signals import EXIT_TERMINATED, Terminated, sigterm_raises
from .config.arguments import (frame_range as _frames, image_size as _size,
                               iteration_list as _iteration_list, list_of as _list_of,
                               positive_count as _positive)

__all__ = ["main"]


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
    from .config.shot import load_shot
    from .shot.run import run_shot

    shot = load_shot(args.shot).with_overrides(frames=args.frames, output=args.out,
                                               checkpoint_every=args.checkpoint_every)
    if args.skip_up_to_date:
        from .output.provenance import up_to_date

        current = up_to_date(shot)
        if current:
            print(f"{shot.output}: up to date, not simulated")
            return 0
        logging.getLogger(__name__).info("%s: %s", shot.output, current.reason)
    report = run_shot(shot, progress_factory=None if args.quiet else Progress,
                      resume=not args.no_resume)
    print(_summarise(report))
    return 0


def cmd_check(args) -> int:
    from .batch import is_batch_file

    if is_batch_file(args.shot):
        from .batch import check_batch

        lines, failed = check_batch(args.shot)
        for line in lines:
            print(line)
        if failed:
            raise CheckFailed(f"{failed} shot(s) of {args.shot} fail their check")
        return 0
    from .shot.check import check_shot

    for line in check_shot(args.shot):
        print(line)
    return 0


def cmd_batch(args) -> int:
    from .batch import run_batch

    outcome = run_batch(args.batch, backend=args.backend, scheduler=args.scheduler,
                        workers=args.workers, force=args.force, summary=args.summary,
                        retries=args.retries, log_dir=args.log_dir, quiet=args.quiet)
    print(outcome.table)
    print(f"summary: {outcome.path}")
    if outcome.interrupted:
        print("secondary batch: stopped: the running shots kept their checkpoints; rerun "
              "the same command to resume", file=sys.stderr)
        return EXIT_TERMINATED
    return 1 if outcome.failed else 0


def cmd_demo(args) -> int:
    from .demo.shot import run_demo
    from .preview import MissingExtra, preview_demo

    report = run_demo(Path(args.out), progress_factory=None if args.quiet else Progress)
    print(_summarise(report))
    if args.no_preview:
        return 0
    try:
        res = preview_demo(Path(args.out),
                           progress=None if args.quiet else Progress("preview"))
    except MissingExtra as err:  # the simulation is done; say how to see it
        print(f"no preview: {err}", file=sys.stderr)
        return 0
    print(f"wrote {res.files[0]} (the secondary motion, right, beside the rig's, left)")
    return 0


def _write_json(path, data) -> None:
    from .errors import InputError
    from .files.atomic import write_json_atomic

    try:
        write_json_atomic(path, data)
    except InputError:  # a pipe or folder in its place: it says so itself
        raise
    except OSError as exc:
        raise InputError(f"cannot write the JSON file ({exc.strerror or exc})", path) from None
    print(f"wrote {path}")


def cmd_compare(args) -> int:
    from .errors import InputError

    if args.report:
        from .compare.reports import compare_reports

        for name in ("tol", "prim", "plot"):
            if getattr(args, name) is not None:
                raise InputError(f"--{name} compares caches, not reports: leave it out "
                                 "with --report", key=f"--{name}")
        res = compare_reports(args.a, args.b, ratio=args.ratio)
        for line in res.lines():
            print(line)
        if args.json:
            _write_json(args.json, res.as_dict())
        if not res.passed:
            raise CheckFailed(f"the reports differ: {'; '.join(res.failures[:3])}"
                              + (" ..." if len(res.failures) > 3 else ""))
        return 0
    from .compare.caches import compare_caches
    from .compare.limits import check_tolerance

    check_tolerance(args.tol)  # a NaN would pass every comparison
    result = compare_caches(args.a, args.b, prims=args.prim, common_frames=args.common_frames)
    for line in result.lines():
        print(line)
    if args.json:
        _write_json(args.json, result.as_dict(args.tol))
    if args.plot:
        from . import usd
        from .compare.plot import plot_deviation

        mpu = usd.stage_info(args.a).meters_per_unit
        print(f"wrote {plot_deviation(result, args.plot, mpu, args.tol)}")
    if result.failures(args.tol):
        raise CheckFailed("; ".join(result.failures(args.tol)))
    return 0


def cmd_preview(args) -> int:
    from .errors import InputError
    from .preview import PreviewOptions, ViewSpec, render_preview

    cache = Path(args.cache)
    out = Path(args.out) if args.out else cache.with_name(cache.stem + ".preview.mp4")
    camera = "turntable" if args.turntable else "follow" if args.follow else "fixed"
    options = PreviewOptions(
        size=args.size, camera=camera, heat=args.heat, text=not args.no_text,
        frames=args.frames, shading="flat" if args.flat else "smooth",
        view=ViewSpec(azimuth=args.azimuth, elevation=args.elevation), exaggerate=args.exaggerate)
    try:
        res = render_preview(cache, out, against=args.against, options=options,
                             progress=None if args.quiet else Progress("preview"))
    except OSError as exc:
        raise InputError(f"cannot write the preview ({exc.strerror or exc})",
                         path=exc.filename or out) from None
    where = res.files[0] if len(res.files) == 1 else f"{len(res.files)} files {res.files[0]} ..."
    print(f"wrote {where}: {res.frames.size} frames, {res.size[0]}x{res.size[1]}, "
          f"{res.render_ms:.0f} ms/frame to render, {res.total_s:.1f} s in all")
    return 0


def cmd_bench(args) -> int:
    import functools

    from .bench.run import BenchSettings, run_bench

    settings = BenchSettings(
        frames=args.frames, models=tuple(args.model) if args.model else (None,),
        types=args.subspace_type, modes=args.modes, clusters=args.clusters,
        constraints=args.constraint, methods=args.method or (None,),
        iterations=args.iterations, corrections=tuple(args.correction),
        checks=tuple(args.check_every) or (0,), full_modes=tuple(args.full_modes) or (0,),
        anatomy=not args.no_anatomy,
        tolerances=args.tolerances,
        reference_tolerance=args.reference_tolerance, repeats=args.repeats)
    run_bench(scenes=args.scene, shots=[args.shot] if args.shot else (), settings=settings,
              out=Path(args.out), echo=functools.partial(print, flush=True))
    return 0


def _add_run(sub) -> None:
    """The ``run`` command's arguments."""
    r = sub.add_parser("run", help="simulate one shot and write its augmented cache and report")
    r.add_argument("shot", help="shot config (YAML)")
    r.add_argument("--frames", type=_frames, help="frame range FIRST:LAST (default: the config's)")
    r.add_argument("--out", help="output cache (default: the config's 'output')")
    r.add_argument("--checkpoint-every", type=_positive, metavar="N",
                   help="save a checkpoint beside the output every N frames; a rerun "
                        "resumes from it (default: no checkpoints)")
    r.add_argument("--no-resume", action="store_true",
                   help="start from the first frame even if a checkpoint matches")
    r.add_argument("--skip-up-to-date", action="store_true",
                   help="do nothing if the output is up to date (same effective config, "
                        "inputs and version)")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)


def _add_check(sub) -> None:
    """The ``check`` command's arguments."""
    c = sub.add_parser("check", help="validate a shot config (or every shot of a batch "
                                     "file) and its inputs without simulating")
    c.add_argument("shot", help="shot config or batch file (YAML)")
    c.set_defaults(func=cmd_check)


def _add_batch(sub) -> None:
    """The ``batch`` command's arguments."""
    from .batch.backend import BACKENDS, DEFAULT_RETRIES

    bt = sub.add_parser("batch", help="run many shots as independent jobs, on local worker "
                                      "processes or a Dask cluster")
    bt.add_argument("batch", help="batch file (YAML): shots, common, preview, checkpoint_every")
    bt.add_argument("--backend", choices=list(BACKENDS), default="local",
                    help="where the jobs run (default: local)")
    bt.add_argument("--scheduler", metavar="ADDRESS",
                    help="a running Dask scheduler (tcp://host:8786); without it the dask "
                         "backend starts a LocalCluster")
    bt.add_argument("--workers", type=_positive, metavar="N",
                    help="worker processes (default: one per core, at most one per shot)")
    bt.add_argument("--force", action="store_true", help="rerun shots that are up to date")
    bt.add_argument("--summary", metavar="PATH",
                    help="where the summary JSON goes (default: <batch>.summary.json beside "
                         "the batch file)")
    bt.add_argument("--retries", type=int, default=DEFAULT_RETRIES, metavar="N",
                    help=f"times a shot whose worker died is run again (default: "
                         f"{DEFAULT_RETRIES})")
    bt.add_argument("--log-dir", metavar="DIR",
                    help="folder of the per-shot logs (default: <batch>.logs/ beside the "
                         "batch file)")
    bt.add_argument("-q", "--quiet", action="store_true",
                    help="no progress: only retries, failures and the summary")
    bt.set_defaults(func=cmd_batch)


def _add_demo(sub) -> None:
    """The ``demo`` command's arguments."""
    d = sub.add_parser("demo", help="build the bundled demo shot and run it")
    d.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    d.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    d.add_argument("--no-preview", action="store_true",
                   help="skip the preview (demo_preview.mp4: the result beside the rig's "
                        "motion; needs the preview extra)")
    d.set_defaults(func=cmd_demo)


def _add_compare(sub) -> None:
    """The ``compare`` command's arguments."""
    m = sub.add_parser("compare", help="per-frame deviation between two caches, or two "
                                       "reports of a shot (--report)")
    m.add_argument("a", help="the first cache (or report, with --report)")
    m.add_argument("b", help="the second cache (or report, with --report)")
    m.add_argument("--report", action="store_true",
                   help="A and B are reports (.report.json): compare their frames, "
                        "convergence, residuals, iterations and timings")
    m.add_argument("--ratio", type=float, default=2.0,
                   help="with --report: how much larger B's residuals, iterations and "
                        "ms/frame may be than A's (default 2)")
    m.add_argument("--json", metavar="PATH", help="also write the comparison as JSON")
    m.add_argument("--tol", type=float, help="exit 1 if the largest deviation is above this "
                                             "(stage units)")
    m.add_argument("--prim", action="append", help="compare only this mesh prim (repeatable)")
    m.add_argument("--common-frames", action="store_true", help="caches that cover different frames: compare the frames both cover and pass (default: exit 1)")
    m.add_argument("--plot", metavar="FILE", help="write a per-frame deviation plot (.png, "
                                                  ".pdf or .svg; needs matplotlib)")
    m.set_defaults(func=cmd_compare)


def _add_preview(sub) -> None:
    """The ``preview`` command's arguments."""
    v = sub.add_parser("preview", help="headless render of a cache: PNG frames, MP4 or GIF",
                       description="Render a cache's meshes (UsdSkel skinned, augmented "
                                   "layers composed) lit, from a camera framed on the whole "
                                   "animation, without a display or GPU. Needs the preview "
                                   "extra: pip install 'secondary[preview]'.")
    v.add_argument("cache", help="USD cache to preview (an augmented layer or any cache)")
    v.add_argument("--against", metavar="OTHER.usd",
                   help="draw this cache on the left with the same camera (e.g. the input)")
    v.add_argument("--out", metavar="FILE",
                   help="output: .mp4 (H.264), .gif, or .png frames (name.####.png); "
                        "default CACHE.preview.mp4 beside the cache")
    cam = v.add_mutually_exclusive_group()
    cam.add_argument("--turntable", action="store_true",
                     help="orbit the character once over the shot")
    cam.add_argument("--follow", action="store_true", help="track the character")
    v.add_argument("--heat", action="store_true",
                   help="colour by the secondary displacement (against the layer's input, "
                        "or --against), with a colour bar")
    v.add_argument("--frames", type=_frames, help="frame range FIRST:LAST (default: the stage's)")
    v.add_argument("--size", type=_size, metavar="WxH",
                   help="image size in pixels (default 512x512 per panel)")
    v.add_argument("--no-text", action="store_true",
                   help="no text, colour bar or divider: the bare render")
    v.add_argument("--flat", action="store_true", help="flat shading (default smooth)")
    v.add_argument("--exaggerate", type=float, default=1.0, metavar="K", help="draw the cache as its input (or --against) plus K times its secondary motion, the frame saying 'secondary xK'; the cache is not changed (default 1)")
    v.add_argument("--azimuth", type=float, default=35.0,
                   help="camera degrees round the up axis from the front (default 35)")
    v.add_argument("--elevation", type=float, default=14.0,
                   help="camera degrees above the horizontal (default 14)")
    v.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    v.set_defaults(func=cmd_preview)


def _add_bench(sub) -> None:
    """The ``bench`` command's arguments."""
    from secondary.subspace import SUBSPACE_TYPES

    b = sub.add_parser("bench", help="speed against error, in the full space and in reduced "
                                     "subspaces: a table, a JSON file and a plot")
    b.add_argument("shot", nargs="?",
                   help="a shot config (YAML): every enabled character of a USD shot, or a "
                        "reference-scene shot (default: the reference scenes)")
    b.add_argument("--scene", action="append", choices=list(REFERENCE_SCENES),
                   help="reference scene (repeatable; default: sphere and elephant when no "
                        "shot is given)")
    b.add_argument("--model", action="append",
                   choices=list(TET_MODELS),
                   help="material model (repeatable; default: the scene's or shot's own)")
    b.add_argument("--frames", type=_positive, metavar="N",
                   help="the first N frames of each scene or shot (default: all)")
    b.add_argument("--modes", type=_list_of(int, "whole numbers"), default="4,8,16,32,64",
                   metavar="LIST", help="subspace modes to measure (default 4,8,16,32,64)")
    b.add_argument("--clusters", type=_list_of(int, "whole numbers"), default="10,50,100,400",
                   metavar="LIST", help="cubature clusters of skinning eigenmodes (default "
                                        "10,50,100,400; at most one per tet)")
    b.add_argument("--subspace-type", type=_list_of(str, "types", SUBSPACE_TYPES),
                   default=",".join(SUBSPACE_TYPES), metavar="LIST",
                   help="subspace types (default: both; none: the full space only)")
    b.add_argument("--constraint", type=_list_of(str, "constraints", ("basis", "weights")),
                   default="basis", metavar="LIST",
                   help="how skinning eigenmodes keep the rig constraint: basis, weights "
                        "(the authors'), or both (default basis)")
    b.add_argument("--method", type=_list_of(str, "methods", ("local_global", "newton")),
                   metavar="LIST",
                   help="reduced solves of skinning eigenmodes: local_global, newton, or "
                        "both (default: local_global for ARAP, newton otherwise; linear "
                        "modes: newton)")
    b.add_argument("--iterations", type=_iteration_list, default="tolerance", metavar="LIST",
                   help="reduced iterations per frame: fixed counts and/or 'tolerance' "
                        "(until a change of 1e-6 of the body's size; default)")
    b.add_argument("--correction", type=_list_of(str, "corrections", ("gap", "none")),
                   default="gap", metavar="LIST", help="cubature corrections of skinning "
                   "eigenmodes: gap (the default), none, or both")
    b.add_argument("--check-every", type=_list_of(int, "whole numbers"), default="none",
                   metavar="LIST", help="also corrected by a full-space step every N frames")
    b.add_argument("--full-modes", type=_list_of(int, "whole numbers", minimum=0), default="0",
                   metavar="LIST", help="skinning eigenmodes: also hold this many of the "
                   "full mesh's lowest constrained modes (subspace key full_modes; "
                   "default 0)")
    b.add_argument("--no-anatomy", action="store_true", help="skip the anatomy columns")
    b.add_argument("--tolerances", type=_list_of(float, "numbers"), default="1e-2,1e-3,1e-4,1e-6",
                   metavar="LIST", help="Newton tolerances of the full-space table, besides "
                                        "the shot's own (none: only the shot's)")
    b.add_argument("--reference-tolerance", type=float, default=1e-9,
                   help="Newton tolerance of the converged reference solve (default 1e-9)")
    b.add_argument("--repeats", type=_positive, default=3, metavar="N",
                   help="subspace timings: each frame the best of N runs (default 3)")
    b.add_argument("--out", default="bench/results",
                   help="folder for the JSON, the plot and the reference cache")
    b.set_defaults(func=cmd_bench)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="secondary",
        description="Physics-based secondary motion (Complementary Dynamics) for rig "
                    "animation caches.")
    p.add_argument("-v", "--verbose", action="store_true", help="log solver details")
    sub = p.add_subparsers(dest="command", required=True)
    _add_run(sub)
    _add_check(sub)
    _add_batch(sub)
    _add_demo(sub)
    _add_compare(sub)
    _add_preview(sub)
    _add_bench(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        with sigterm_raises():
            return args.func(args)
    except SecondaryError as err:
        print(f"secondary {args.command}: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("interrupted: the previous output is as it was (a checkpoint, if any, is "
              "kept)", file=sys.stderr)
        return 130
    except Terminated:
        print(f"secondary {args.command}: stopped by SIGTERM: the previous output is as it "
              "was, no temporary file is left, and a checkpoint (if any) is kept: rerun the "
              "same command to resume", file=sys.stderr)
        return EXIT_TERMINATED


if __name__ == "__main__":
    sys.exit(main())
