"""Golden shots: small shots whose expected points the project's own code produced.

Each ``<name>.yaml`` here is a shot config; ``<name>.npz`` holds what its output renders
at the simulated frames: the world-space points (stage units, float32) of every
simulated mesh, every :data:`STRIDE`-th point, with the frames and each mesh's size. A
regression test (``tests/pipeline/test_golden.py``) reruns every shot and compares its
points with these within :data:`TOLERANCE` of the mesh's size, not bit for bit: other
CPUs and BLAS builds round differently, and Newton stops within its tolerance (1e-6 of
the size) of the minimiser, not on it.

Inputs are made, not stored: ``demo_anim.usdc`` is the demo character
(``pipeline.demo.shot.build_demo_cache``), built into the run's folder; a reference scene
comes from ``../shared/assets`` (the shot is skipped without it).

Usage::

    python shots/golden/make_golden.py            # rerun every golden shot, rewrite its .npz
    python shots/golden/make_golden.py --check    # rerun and compare; exit 1 outside TOLERANCE
    python shots/golden/make_golden.py NAME ...   # only these shots

Regenerate only for an intended change of the results, and say why in the commit.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

GOLDEN = Path(__file__).resolve().parent
REPO = GOLDEN.parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

#: the largest point deviation allowed, as a fraction of the mesh's bounding-box diagonal.
#: Measured on these shots: no reused factorisations, or a Newton tolerance of 1e-8 or
#: 1e-5 instead of 1e-6, move the points by at most 3e-6 of the size; a Young's modulus
#: changed by 0.1% moves them by 8e-5 to 5e-4 (2%: 1.6e-3 to 1e-2).
TOLERANCE = 2e-5
#: every STRIDE-th render point is stored (keeps each file to tens of kB)
STRIDE = 7
#: the input a golden config names to get the demo character built for it
DEMO_INPUT = "demo_anim.usdc"


def golden_shots(names=()) -> list[Path]:
    """The golden shot configs (all, or those named)."""
    shots = sorted(GOLDEN.glob("*.yaml"))
    if names:
        shots = [p for p in shots if p.stem in names]
        missing = set(names) - {p.stem for p in shots}
        if missing:
            raise SystemExit(f"no golden shot named {sorted(missing)}")
    return shots


def prepare(path: Path, workdir: Path, overrides=None):
    """The shot of ``path`` with its input made or found and its output in ``workdir``;
    None when its input needs the shared assets and they are missing. ``overrides``
    (``{"solver": {...}}`` and the like) are merged into the config's data first."""
    from pipeline.config.shot import shot_from_dict
    from pipeline.config.yamlload import load_yaml
    from pipeline.reference.scene import assets_dir

    data = load_yaml(path, "shot config")
    for key, value in (overrides or {}).items():
        data[key] = (data.get(key) or {}) | value if isinstance(value, dict) else value
    shot = shot_from_dict(data, path)
    inp = shot.input
    if inp.name == DEMO_INPUT:
        from pipeline.demo.shot import build_demo_cache

        inp = workdir / DEMO_INPUT
        if not inp.exists():
            build_demo_cache(inp)
    elif not inp.exists() and "assets" in inp.parts:
        inp = assets_dir().joinpath(*inp.parts[inp.parts.index("assets") + 1:])
        if not inp.exists():
            return None
    return replace(shot, input=inp, output=workdir / f"{path.stem}{shot.output.suffix}")


def run_golden(path: Path, workdir: Path, overrides=None):
    """Run a golden shot; returns its points as stored (see :func:`save`), or None
    without its input."""
    from pipeline import usd
    from pipeline.shot.run import run_shot

    shot = prepare(path, workdir, overrides)
    if shot is None:
        return None
    report = run_shot(shot)
    prims = [c["prim"] for c in report["characters"] if c.get("enabled", True)]
    first, last = report["frames"]
    frames, rendered = usd.rendered_points(shot.output, np.arange(first, last + 1.0))
    out = {"frames": np.asarray(frames, dtype=np.float64)}
    for prim, P in rendered.items():  # a reference scene's mesh is <prim>/render
        if any(prim == p or prim.startswith(p + "/") for p in prims):
            out[prim] = P[:, ::STRIDE].astype(np.float32)
            out[f"{prim}:size"] = np.float64(np.linalg.norm(np.ptp(P[0], axis=0)))
    return out


def npz_path(path: Path) -> Path:
    return path.with_suffix(".npz")


def save(path: Path, data: dict) -> Path:
    """Write a golden shot's points as ``<name>.npz`` (keys: ``frames``, each prim path,
    and ``<prim>:size``)."""
    target = npz_path(path)
    np.savez_compressed(target, **{_key(k): v for k, v in data.items()})
    return target


def load(path: Path) -> dict:
    with np.load(npz_path(path)) as z:
        return {_unkey(k): z[k] for k in z.files}


def _key(k: str) -> str:  # npz keys are file names inside a zip: no "/"
    return k.replace("/", "|")


def _unkey(k: str) -> str:
    return k.replace("|", "/")


def deviations(expected: dict, got: dict) -> dict:
    """Prim -> its largest point deviation over its size; raises ValueError where the two
    do not hold the same frames, prims or point counts."""
    if not np.array_equal(expected["frames"], got["frames"]):
        raise ValueError(f"frames differ: {expected['frames']} against {got['frames']}")
    prims = sorted(k for k in expected if k != "frames" and not k.endswith(":size"))
    have = sorted(k for k in got if k != "frames" and not k.endswith(":size"))
    if prims != have:
        raise ValueError(f"meshes differ: {prims} against {have}")
    out = {}
    for p in prims:
        A, B = expected[p].astype(np.float64), got[p].astype(np.float64)
        if A.shape != B.shape:
            raise ValueError(f"{p}: points differ in shape: {A.shape} against {B.shape}")
        out[p] = float(np.max(np.linalg.norm(A - B, axis=-1))) / float(expected[f"{p}:size"])
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help="golden shots to run (default: all)")
    parser.add_argument("--check", action="store_true",
                        help="compare with the stored points instead of rewriting them")
    args = parser.parse_args(argv)
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for path in golden_shots(args.names):
            got = run_golden(path, Path(tmp))
            if got is None:
                print(f"{path.stem}: skipped (its input is not here)")
                continue
            if not args.check:
                print(f"wrote {save(path, got)}")
                continue
            dev = deviations(load(path), got)
            worst = max(dev.values(), default=0.0)
            ok = worst <= TOLERANCE
            failed += not ok
            print(f"{path.stem}: largest deviation {worst:.3g} of the size "
                  f"({'ok' if ok else 'ABOVE'} {TOLERANCE:g})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
