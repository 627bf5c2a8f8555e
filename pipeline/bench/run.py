"""``secondary bench``: speed against error, in the full space and in reduced subspaces.

Targets are reference scenes by name (default sphere and elephant) and shot files (a
USD shot, every enabled character, or a reference-scene shot). For each character of a
target and each material model (a :class:`pipeline.bench.cases.BenchCase`), limited to
its first ``frames`` frames and started at rest:

1. the converged full-space reference (:func:`pipeline.bench.full.reference_solve`,
   Newton to ``reference_tolerance``; cached in ``<out>/cache/``, so a rerun skips it);
2. the full-space tolerance table: the same character at Newton tolerances
   ``tolerances`` and at the shot's own settings (:func:`pipeline.bench.full.tolerance_rows`);
3. every subspace configuration, types x modes x clusters (skinning eigenmodes also x
   constraints x methods; both x iteration counts) (:mod:`pipeline.bench.subspace`).

Each row has its ms per frame (median and p90, the solve alone and with the map to the
render vertices) and its error against the reference (:mod:`pipeline.bench.measures`). The
tables go to ``echo``, the numbers to ``<out>/bench_<target>.json`` and, when matplotlib
is installed, a log-log plot of ms per frame against error to ``<out>/bench_<target>.png``
(:mod:`pipeline.bench.plot`).
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from secondary.solver import SimulationError
from secondary.subspace import SUBSPACE_TYPES

from .cases import BenchCase, scene_cases, shot_cases, target_name
from .contact import CONTACT_HEADER, contact_line, contact_rows
from .measures import ERROR_DEFINITION
from .full import (FULL_HEADER, SENSITIVITY, TOLERANCES, full_line, reference_row,
                   reference_solve, sensitivity_solve, tolerance_rows)
from .plot import MISSING_MATPLOTLIB, plot_cases
from .measures import relative_error_shifted, render_error
from .subspace import (CONSTRAINTS, CORRECTIONS, METHODS, configurations, failure_row,
                       run_configuration, subspace_header, subspace_line)
from ..errors import InputError
from ..files.atomic import write_json_atomic
from ..output.versions import versions

__all__ = ["run_bench", "measure_case", "BenchSettings", "pareto_front", "DEFAULT_SCENES",
           "TOLERANCES"]

#: the reference scenes measured when neither a scene nor a shot is given
DEFAULT_SCENES = ("sphere", "elephant")


@dataclass(frozen=True)
class BenchSettings:
    """What ``secondary bench`` runs on each case.

    Attributes
    ----------
    frames : int or None
        The first ``frames`` frames of each target (None: all).
    models : tuple of str or None
        Material models (None: the target's own).
    types : tuple of str
        Subspace types (``skinning_eigenmodes``, ``linear_modes``).
    modes, clusters : tuple of int
        Subspace sizes (clusters for skinning eigenmodes only; capped at one per tet).
    constraints : tuple of str
        How skinning eigenmodes keep the rig constraint: ``basis``, ``weights`` (the
        authors').
    methods : tuple of str or None
        Reduced solves of skinning eigenmodes, ``local_global`` or ``newton`` (None: the
        shot's, else local-global for ARAP and Newton otherwise). Linear modes: Newton.
    iterations : tuple of int or None
        Reduced iterations per frame: a fixed count, or None (to the tolerance).
    corrections : tuple of str
        Cubature corrections of skinning eigenmodes: ``gap`` (the default), ``none``.
    checks : tuple of int
        Full-space checks of skinning eigenmodes that correct the state every N frames
        (0: none).
    full_modes : tuple of int
        Lowest constrained full-mesh modes added to skinning eigenmodes' bases (0: none).
    anatomy : bool
        The anatomy columns of each subspace row (floor, one step, amplitude, lag).
    tolerances : tuple of float
        Newton tolerances of the full-space table (besides the shot's own).
    reference_tolerance : float
        Newton tolerance of the converged reference.
    repeats : int
        Subspace timings: each frame the best of this many runs.
    """

    frames: int | None = None
    models: tuple = (None,)
    types: tuple = SUBSPACE_TYPES
    modes: tuple = (4, 8, 16, 32, 64)
    clusters: tuple = (10, 50, 100, 400)
    constraints: tuple = ("basis",)
    methods: tuple = (None,)
    iterations: tuple = (None,)
    corrections: tuple = ("gap",)
    checks: tuple = (0,)
    full_modes: tuple = (0,)
    anatomy: bool = True
    tolerances: tuple = TOLERANCES
    reference_tolerance: float = 1e-9
    repeats: int = 3

    def __post_init__(self):
        bad = [t for t in self.types if t not in SUBSPACE_TYPES]
        if bad:
            raise InputError(f"unknown subspace type {bad[0]!r}: one of "
                             f"{', '.join(SUBSPACE_TYPES)}", key="--subspace-type")
        for name in ("modes", "clusters"):
            if any(int(v) < 1 for v in getattr(self, name)):
                raise InputError(f"{name} must be whole numbers of at least 1",
                                 key=f"--{name}")
        for name, allowed in (("constraints", CONSTRAINTS), ("methods", METHODS + (None,))):
            bad = [v for v in getattr(self, name) if v not in allowed]
            if bad or not getattr(self, name):
                raise InputError(f"{name}: {bad[0] if bad else 'none'!r} is not one of "
                                 f"{', '.join(str(a) for a in allowed)}",
                                 key=f"--{name[:-1]}")
        bad = [c for c in self.corrections if c not in CORRECTIONS]
        if bad or not self.corrections:
            raise InputError(f"corrections: {bad[0] if bad else 'none'!r} is not one of "
                             f"{', '.join(CORRECTIONS)}", key="--correction")
        if not self.checks or any(int(c) < 0 for c in self.checks):
            raise InputError("checks must be whole numbers of at least 0", key="--check-every")
        if not self.full_modes or any(int(c) < 0 for c in self.full_modes):
            raise InputError("full modes must be whole numbers of at least 0",
                             key="--full-modes")
        if not self.iterations or any(i is not None and int(i) < 1 for i in self.iterations):
            raise InputError("iterations must be whole numbers of at least 1 or None (to "
                             "the tolerance)", key="--iterations")
        if self.frames is not None and self.frames < 1:
            raise InputError("frames must be at least 1", key="--frames")
        if self.repeats < 1:
            raise InputError("repeats must be at least 1", key="--repeats")
        if not all(0 < t < float("inf") for t in self.tolerances):
            raise InputError("Newton tolerances must be positive and finite",
                             key="--tolerances")
        if not 0 < self.reference_tolerance < float("inf"):
            raise InputError("the Newton tolerance must be positive and finite, got "
                             f"{self.reference_tolerance:g}", key="--reference-tolerance")


def pareto_front(rows: list) -> list:
    """Names of the rows no other row beats on both error and ms per frame (with the map),
    fastest first."""
    ok = [r for r in rows if "err" in r and not r.get("reference")]
    front = [r for r in ok if not any(
        o["err"] <= r["err"] and o["ms_with_map_median"] <= r["ms_with_map_median"]
        and (o["err"] < r["err"] or o["ms_with_map_median"] < r["ms_with_map_median"])
        for o in ok)]
    return [r["config"] for r in sorted(front, key=lambda r: r["ms_with_map_median"])]


def measure_case(case: BenchCase, settings: BenchSettings, out: Path, echo=print) -> dict:
    """Every row of one case (see the module docstring), as the results file has it."""
    t0 = time.perf_counter()
    ch = case.character
    data = case.describe()
    if echo:
        tets = f"{data['tets']} tets, " if data["tets"] else ""
        echo(f"\n{case.label}: {data['vertices']} sim vertices, {tets}"
             f"{data['render_vertices']} render vertices, {data['frames']} frames, "
             f"momentum leaking {'on' if data['momentum_leaking'] else 'off'}, rest shape "
             f"{data['rest_shape']}, rig given as {data['rig_input']}")
        for note in case.notes:
            echo(f"  note: {note}")
    ref = reference_solve(case, settings.reference_tolerance, Path(out) / "cache", echo)
    ref_render = np.stack([ch.embedding @ u for u in ref["u_c"]])
    data["reference"] = {"tolerance": settings.reference_tolerance, "cached": ref["cached"],
                         "file": ref["path"],
                         "unconverged_frames": int(np.sum(~ref["converged"])),
                         "err_one_frame_later": relative_error_shifted(ref_render, 1)}
    if settings.anatomy:
        stiffer = sensitivity_solve(case, settings.reference_tolerance, Path(out) / "cache",
                                    echo)
        if stiffer is not None:
            e = render_error(np.stack([ch.embedding @ u for u in stiffer["u_c"]]),
                             ref_render, ch.render_size)
            data["reference"]["sensitivity"] = {
                "moduli_change": SENSITIVITY, "err": e["err"],
                "err_first_10_frames": e["err_first_10_frames"]}
    if echo:
        echo(f"  the reference against itself one frame later: err "
             f"{data['reference']['err_one_frame_later']:.3f} (a scale for the errors below)")
        sens = data["reference"].get("sensitivity")
        if sens:
            echo(f"  the reference with its moduli {SENSITIVITY:.1%} larger: err "
                 f"{sens['err_first_10_frames']:.1e} after 10 frames, {sens['err']:.1e} over "
                 "the shot (the full solve's own sensitivity)")
        echo(FULL_HEADER)
    rows = [reference_row(case, ref, settings.reference_tolerance)]
    if echo:
        echo(full_line(rows[0]) + ("   (timing of the cached run)" if ref["cached"] else ""))
    rows += tolerance_rows(case, ref, ref_render, settings.tolerances, echo)
    failed = []
    if not case.tet_mesh:
        data["notes"].append("a surface (mass-spring) body: subspaces need a tet mesh; "
                             "full space only")
    else:
        configs = configurations(settings.types, settings.modes, settings.clusters,
                                 ch.mesh.n_tets, case.shot_subspace, settings.constraints,
                                 settings.methods, settings.iterations,
                                 settings.corrections, settings.checks,
                                 settings.full_modes)
        width = max([12] + [len(c.name) for c in configs])
        if echo and configs:
            echo(subspace_header(width))
        with tempfile.TemporaryDirectory(prefix="secondary-bench-") as work:
            for cfg in configs:
                try:
                    row = run_configuration(case, cfg, ref_render, settings.repeats,
                                            Path(work),
                                            ref["u_c"] if settings.anatomy else None)
                except (ValueError, SimulationError) as err:
                    failed.append(failure_row(cfg, err))
                    if echo:
                        echo(f"  {cfg.name:{width}s} {failed[-1]['status']}: {err}")
                    continue
                rows.append(row)
                if echo:
                    echo(subspace_line(row, width))
    data["rows"] = rows
    data["failed"] = failed
    data["pareto"] = pareto_front(rows)
    data["seconds"] = time.perf_counter() - t0
    if echo:
        echo(f"  fastest for its error (Pareto front): {'; '.join(data['pareto'])}")
    return data


def _finite(obj):
    """The results with non-finite floats as None (JSON has no inf or NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _contact(shot: Path, case, echo) -> dict | None:
    """The contact rows of a shot with ``contact`` (:mod:`pipeline.bench.contact`)."""
    frames = case.character.frames
    rows = contact_rows(shot, (float(frames[0]), float(frames[-1])) if len(frames) else None)
    if rows is not None and echo:
        echo(f"\n{CONTACT_HEADER}")
        echo(contact_line("without", rows["without"][0]))
        echo(contact_line("with", rows["with"][0], f"{rows['ratio']:.2f}x"))
    return rows


def _targets(scenes, shots, settings: BenchSettings):
    """(name, cases, notes) of each target, read when its turn comes."""
    for scene in scenes:
        yield scene, scene_cases(scene, settings.frames, settings.models), [], None
    for shot in shots:
        yield *shot_cases(shot, settings.frames, settings.models), shot


def run_bench(scenes=None, shots=(), settings: BenchSettings = BenchSettings(),
              out: Path = Path("bench/results"), echo=print) -> dict:
    """Run the benchmark on reference scenes (names) and shot files; write
    ``bench_<target>.json`` (and ``.png``) under ``out``. Returns {target: results}."""
    shots = [Path(s) for s in (shots or ())]
    scenes = list(scenes) if scenes else ([] if shots else list(DEFAULT_SCENES))
    out = Path(out)
    results = {}
    for name, cases, notes, shot in _targets(scenes, shots, settings):
        name = target_name(name)
        for note in notes:
            if echo:
                echo(f"note: {note}")
        data = {"target": name, "source": cases[0].source if cases else None,
                "error": ERROR_DEFINITION,
                "error_sim_vertices": "error (full-space rows): max_f |u_c - u_c_ref|_inf / "
                                      "max_f |u_c_ref|_inf on the sim vertices",
                "timing": (f"one BLAS thread; subspace rows: each frame the best of "
                           f"{settings.repeats} runs (configurations slower than 50 ms a "
                           "frame run once); full-space rows: one run"),
                "start": "every solve starts at rest on the first frame's rig pose (no "
                         "preroll, no initial velocity, no restart at rig cuts)",
                "settings": asdict(settings), "notes": notes,
                "cases": [measure_case(c, settings, out, echo) for c in cases],
                "versions": versions()}
        if shot is not None and cases:
            data["contact"] = _contact(shot, cases[0], echo)
        js = out / f"bench_{name}.json"
        write_json_atomic(js, _finite(data))
        png = plot_cases(data["cases"], out / f"bench_{name}.png")
        if echo:
            echo(f"wrote {js}" + (f" and {png}" if png else ""))
            if png is None and data["cases"]:
                echo(MISSING_MATPLOTLIB)
        results[name] = data
    return results
