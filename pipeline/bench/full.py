"""The full-space solves of ``secondary bench``: the converged reference, and the
tolerance table.

The reference is Newton to ``reference_tolerance`` (default 1e-9 of the body's size)
with a fresh factorisation every iteration and room to converge (200 iterations),
through the pipeline's own :func:`pipeline.shot.simulate.simulate`. It is cached in
``<out>/cache/`` under a digest of everything it depends on (the sim mesh, the rig
Jacobian and every frame's rig displacement, the material, the solver settings, the
tolerance and the package version), so a rerun of the same shot and frames reads it
back. Then the same character at looser Newton tolerances (the shot's other settings
unchanged; the shot's own tolerance is marked ``shot_settings``): ms per frame,
iterations, and the errors of :mod:`pipeline.bench.measures`, plus the older
``error = max_f |u_c - u_c^ref|_inf / max_f |u_c^ref|_inf`` on the sim vertices.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..files.atomic import atomic_file
from ..files.digest import feed
from .cases import BenchCase
from .measures import frame_times, render_error
from ..output.versions import versions
from ..shot.simulate import SimCharacter, simulate

__all__ = ["reference_solve", "tolerance_rows", "case_digest", "sensitivity_solve",
           "TOLERANCES", "REFERENCE_MAX_ITERATIONS", "SENSITIVITY"]

log = logging.getLogger(__name__)

#: Newton tolerances of the full-space table (besides the shot's own)
TOLERANCES = (1e-2, 1e-3, 1e-4, 1e-6)

#: Newton's iteration cap for the reference solve
REFERENCE_MAX_ITERATIONS = 200

#: the format of a cached reference file (bump when its contents change)
REFERENCE_FORMAT = 2


def _reference_character(ch: SimCharacter, tolerance: float) -> SimCharacter:
    newton = replace(ch.settings.newton, tolerance=tolerance, reuse_factorization=False,
                     max_iterations=REFERENCE_MAX_ITERATIONS)
    return replace(ch, settings=replace(ch.settings, newton=newton), subspace=None)


def case_digest(case: BenchCase, tolerance: float) -> str:
    """What the reference of ``case`` depends on, as 16 hex digits."""
    ch = _reference_character(case.character, tolerance)
    h = hashlib.sha256()
    feed(h, {"format": REFERENCE_FORMAT, "version": versions().get("secondary"),
              "X": np.asarray(ch.mesh.X), "T": np.asarray(getattr(ch.mesh, "T", [])),
              "J": ch.J, "material": ch.material, "settings": ch.settings.as_dict(),
              "frames": np.asarray(ch.frames, dtype=float)})
    for i in range(len(ch.frames)):
        feed(h, np.asarray(ch.rig_displacement(i), dtype=float))
    return h.hexdigest()[:16]


def _prim_name(prim: str) -> str:
    return prim.strip("/").replace("/", "_") or "body"


def reference_solve(case: BenchCase, tolerance: float, cache_dir: Path, echo=None,
                    name: str = "reference") -> dict:
    """The converged full-space solve of ``case``, computed once and cached.

    Returns
    -------
    dict with ``u_c`` (F, n, 3), ``ms`` (F,) per-frame solve times of the run that made
    it, ``iterations`` (F,), ``converged`` (F,) bool, ``residual`` (F,), ``cached``
    (whether it was read back), ``path``.
    """
    ch = _reference_character(case.character, tolerance)
    key = case_digest(case, tolerance)
    path = Path(cache_dir) / (f"{name}_{case.target}_{_prim_name(ch.prim)}_{case.model}_"
                              f"{len(ch.frames)}f_{key}.npz")
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as f:
                out = {k: np.array(f[k]) for k in ("u_c", "ms", "iterations", "converged",
                                                   "residual")}
                stored = str(f["key"][()])
            if stored == key and out["u_c"].shape == (len(ch.frames), ch.mesh.n_vertices, 3):
                return out | {"cached": True, "path": str(path)}
            log.warning("%s: a reference cache of another shot: recomputing", path)
        except (OSError, ValueError, KeyError) as err:
            log.warning("%s: unreadable reference cache (%s): recomputing", path, err)
    if echo:
        echo(f"{case.label}: the full-space reference ({len(ch.frames)} frames, Newton "
             f"tolerance {tolerance:g}, a new factorisation every iteration); cached in {path}")
    done = simulate(ch)
    u_c, rep = done.u_c, done.report
    d = rep.as_dict()
    out = {"u_c": u_c, "ms": np.array(d["ms_per_frame"], dtype=float),
           "iterations": np.array(d["newton_iterations"]),
           "converged": np.array(d["converged"], dtype=bool),
           "residual": np.array(d["constraint_residual"], dtype=float)}
    bad = int(np.sum(~out["converged"]))
    if bad:
        log.warning("%s: the reference did not converge on %d frame(s)", case.label, bad)
    with atomic_file(path, "wb") as f:
        np.savez(f, key=np.array(key), **out)
    return out | {"cached": False, "path": str(path)}


#: the change of the material's moduli of the sensitivity solve (0.1% stiffer)
SENSITIVITY = 1e-3

#: the moduli a material's dataclass may carry (scaled together: Poisson's ratio kept)
_MODULI = ("k", "mu", "lam")


def sensitivity_solve(case: BenchCase, tolerance: float, cache_dir: Path, echo=None):
    """The reference of ``case`` with every modulus of its material ``1 + SENSITIVITY``
    times larger (Young's modulus 0.1% up, Poisson's ratio kept), computed and cached as
    the reference is (:func:`reference_solve`): how far any tiny change of the model moves
    the converged motion, a scale for reading a subspace's error over a long shot. None
    for a material without such moduli (a mass-spring surface)."""
    material = case.character.material
    if not dataclasses.is_dataclass(material):
        return None
    names = [f.name for f in dataclasses.fields(material) if f.name in _MODULI]
    if not names:
        return None
    stiffer = dataclasses.replace(material, **{n: getattr(material, n) * (1.0 + SENSITIVITY)
                                               for n in names})
    perturbed = replace(case, character=replace(case.character, material=stiffer))
    if echo:
        echo(f"{case.label}: the reference with the moduli {SENSITIVITY:.1%} larger (the "
             "full solve's own sensitivity)")
    return reference_solve(perturbed, tolerance, cache_dir, None, name="sensitivity")


def _map_ms(E, u_c: np.ndarray) -> tuple:
    """Render displacements (F, r, 3) of ``u_c`` (F, n, 3) and the ms of each map."""
    out, ms = [], []
    for u in u_c:
        t0 = time.perf_counter()
        out.append(E @ u)
        ms.append(1e3 * (time.perf_counter() - t0))
    return np.array(out), np.array(ms)


def reference_row(case: BenchCase, ref: dict, tolerance: float) -> dict:
    """The reference's own row (its timing from the run that computed it)."""
    ch = case.character
    _, map_ms = _map_ms(ch.embedding, ref["u_c"])
    return {"config": f"full space, reference (tolerance {tolerance:g})", "type": "full",
            "tolerance": tolerance, "reference": True, "shot_settings": False,
            "ms_per_frame": float(np.mean(ref["ms"])),
            "ms_per_frame_median": float(np.median(ref["ms"])),
            **frame_times(ref["ms"], ref["ms"] + map_ms),
            "newton_iterations_per_frame": float(np.mean(ref["iterations"])),
            "max_newton_iterations": int(np.max(ref["iterations"])),
            "converged_frames": int(np.sum(ref["converged"])), "frames": case.n_frames,
            "error": 0.0, "err": 0.0, "err_first_10_frames": 0.0,
            "max_deviation_over_size": 0.0,
            "max_constraint_residual": float(np.max(ref["residual"])),
            "timing_from_cache": bool(ref["cached"])}


def tolerance_rows(case: BenchCase, ref: dict, ref_render: np.ndarray, tolerances,
                   echo=None) -> list:
    """The character at each Newton tolerance (and at the shot's own), as rows."""
    ch = case.character
    own = float(ch.settings.newton.tolerance)
    tols = sorted(set(float(t) for t in tolerances) | {own}, reverse=True)
    u_ref = ref["u_c"]
    scale = float(np.max(np.abs(u_ref))) or 1.0
    rows = []
    for tol in tols:
        c = replace(ch, settings=replace(ch.settings,
                                         newton=replace(ch.settings.newton, tolerance=tol)))
        t0 = time.perf_counter()
        done = simulate(c)
        u_c, rep, solver = done.u_c, done.report, done.solver
        wall = time.perf_counter() - t0
        d = rep.as_dict()
        render, map_ms = _map_ms(ch.embedding, u_c)
        ms = np.array(d["ms_per_frame"], dtype=float)
        row = {"config": f"full space, tolerance {tol:g}" + (" (the shot's)" if tol == own
                                                             else ""),
               "type": "full", "tolerance": tol, "reference": False,
               "shot_settings": tol == own,
               "ms_per_frame": 1000.0 * wall / max(case.n_frames, 1),
               "ms_per_frame_median": float(np.median(ms)),
               **frame_times(ms, ms + map_ms),
               "newton_iterations_per_frame": float(np.mean(d["newton_iterations"])),
               "max_newton_iterations": int(max(d["newton_iterations"])),
               "converged_frames": int(sum(d["converged"])), "frames": case.n_frames,
               "error": float(np.max(np.abs(u_c - u_ref))) / scale,
               **render_error(render, ref_render, ch.render_size),
               "max_constraint_residual": float(max(d["constraint_residual"])),
               "substeps_added": int(sum(s - 1 for s in d["substeps"])),
               "max_secondary_displacement": float(max(d["secondary_displacement"])),
               "backend": solver.backend}
        rows.append(row)
        if echo:
            echo(full_line(row))
    return rows


FULL_HEADER = ("  full space              tolerance  ms/frame  med/p90 ms (+map)   iters  "
               "converged    error      err   maxdev  residual")


def full_line(r: dict) -> str:
    """One row of the full-space table."""
    name = "reference" if r["reference"] else ("shot's settings" if r["shot_settings"]
                                               else "")
    return (f"  {name:22s} {r['tolerance']:9.0e} {r['ms_per_frame']:9.1f} "
            f"{r['ms_with_map_median']:8.1f} / {r['ms_with_map_p90']:7.1f} "
            f"{r['newton_iterations_per_frame']:6.2f} {r['converged_frames']:5d}/"
            f"{r['frames']:<5d} {r['error']:8.1e} {r['err']:8.1e} "
            f"{r['max_deviation_over_size']:8.1e} {r['max_constraint_residual']:9.1e}")

