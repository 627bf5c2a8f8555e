"""The reduced-subspace rows of ``secondary bench``: one configuration, timed and measured.

A configuration is a subspace type and size, and how it is solved
(:class:`Configuration`). Its row: the
precompute (build the subspace, the reduced solver and the render map; best of the
repeats) and the same from a saved file (``cached_precompute_s``: load, solver, map),
the median and p90 ms per frame of the reduced solve alone and with the map to the
render vertices in float32 (each frame the best of the repeats; a configuration slower
than :data:`SLOW_MS` a frame runs once), iterations, the largest constraint residual,
and the errors of :mod:`pipeline.bench.measures` against the full-space reference.

The solve: skinning eigenmodes with cluster cubature, by the configuration's ``method``
when it names one, else the shot's ``subspace`` method, else local-global for ARAP and
Newton otherwise; linear modes with Newton on the exact energy over all tets. Skinning
eigenmodes keep the rig constraint on the basis (``constraint: basis``) or, as the
authors do, on every weight (``weights``). The iteration policy is the configuration's
fixed ``iterations`` when it gives them, else the shot's ``subspace`` config where it
gives one, else :class:`secondary.subspace.ReducedSettings`' defaults (to a change of
1e-6 of the body's size, at most 200). Each frame is given the rig parameters when the
case has them (the fast path a rig with affine handles or joints allows), else the rig
displacement.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from secondary.materials import ARAP
from secondary.solver import SimulationError
from secondary.subspace import (ReducedSettings, ReducedSolver, RenderMap, SubspaceSpec,
                                build_subspace, load_subspace, save_subspace)
from secondary.subspace.anatomy import anatomy
from secondary.subspace.full_check import CheckedReducedSolver, FullCheck

from .cases import BenchCase
from .measures import frame_times, render_error

__all__ = ["Configuration", "configurations", "reduced_settings", "run_configuration",
           "failure_row", "SLOW_MS", "CONSTRAINTS", "METHODS", "SUBSPACE_HEADER",
           "subspace_header", "subspace_line"]

#: a configuration slower than this (ms a frame, median) is run once
SLOW_MS = 50.0

SHORT = {"skinning_eigenmodes": "eig", "linear_modes": "lin"}

#: how skinning eigenmodes keep the rig constraint (:class:`secondary.subspace.SubspaceSpec`)
CONSTRAINTS = ("basis", "weights")

#: the reduced solves a configuration may name (None: picked by the material)
METHODS = ("local_global", "newton")

#: the cubature corrections of skinning eigenmodes (:class:`secondary.subspace.ReducedSettings`
#: ``gap_correction``): ``gap`` (the default) or ``none``
CORRECTIONS = ("gap", "none")


@dataclass(frozen=True)
class Configuration:
    """A subspace to measure: ``type``, ``modes`` and (skinning eigenmodes) ``clusters``,
    ``constraint`` (one of :data:`CONSTRAINTS`) and ``method`` (one of :data:`METHODS`;
    None: by the material); ``iterations`` a fixed count per frame (None: to the
    tolerance); ``correction`` one of :data:`CORRECTIONS`; ``check`` a full-space step
    from the reduced state every this many frames, which then corrects it (0: none;
    :class:`secondary.subspace.full_check.CheckedReducedSolver`). The name is
    ``eig 16x100`` or ``lin 64``, followed by what was asked of it beyond the defaults
    (``eig 16x100 weights newton 5it``, ``eig 16x100 nogap``, ``eig 16x100 check5``)."""

    type: str
    modes: int
    clusters: int | None = None
    constraint: str = "basis"
    method: str | None = None
    iterations: int | None = None
    correction: str = "gap"
    check: int = 0
    full_modes: int = 0

    @property
    def name(self) -> str:
        size = f"{self.modes}" if self.clusters is None else f"{self.modes}x{self.clusters}"
        words = [SHORT.get(self.type, self.type), size]
        if self.constraint != "basis":
            words.append(self.constraint)
        if self.method is not None:
            words.append(self.method.replace("_", "-"))
        if self.iterations is not None:
            words.append(f"{self.iterations}it")
        if self.type == "skinning_eigenmodes" and self.correction != "gap":
            words.append("nogap")
        if self.check:
            words.append(f"check{self.check}")
        if self.full_modes:
            words.append(f"+{self.full_modes}full")
        return " ".join(words)

    def spec(self) -> SubspaceSpec:
        return SubspaceSpec(type=self.type, modes=self.modes, clusters=self.clusters or 1,
                            constraint=self.constraint, full_modes=self.full_modes)


def configurations(types, modes, clusters, n_tets: int, shot_subspace=None,
                   constraints=("basis",), methods=(None,), iterations=(None,),
                   corrections=("gap",), checks=(0,), full_modes=(0,)) -> list:
    """Every configuration of the sweep: skinning eigenmodes at each modes x clusters x
    constraints x methods x iterations x corrections x checks x full modes (clusters
    capped at one per tet, duplicates dropped), linear modes at each modes x iterations
    (always Newton, the constraint on the basis), and the shot's own subspace if it is
    not among them."""
    out = []
    for kind in types:
        for m in modes:
            if kind == "skinning_eigenmodes":
                out += [Configuration(kind, int(m), int(min(k, n_tets)), c, meth, it, cor,
                                      int(chk), int(f))
                        for k in clusters for c in constraints for meth in methods
                        for it in iterations for cor in corrections for chk in checks
                        for f in full_modes]
            else:
                out += [Configuration(kind, int(m), iterations=it) for it in iterations]
    own = shot_subspace
    if own is not None and getattr(own, "modes", None):
        k = getattr(own, "clusters", None)
        skin = own.type == "skinning_eigenmodes"
        out.append(Configuration(own.type, int(own.modes),
                                 int(min(k or 100, n_tets)) if skin else None,
                                 full_modes=int(own.full_modes) if skin else 0))
    return list(dict.fromkeys(out))


def reduced_settings(case: BenchCase, cfg: Configuration) -> ReducedSettings:
    """How the configuration is solved (see the module docstring)."""
    own = case.shot_subspace
    eig = cfg.type == "skinning_eigenmodes"
    method = cfg.method or (getattr(own, "method", None) if own is not None else None)
    if method is None or not eig:
        method = "local_global" if eig and isinstance(case.character.material, ARAP) \
            else "newton"
    policy = {}
    if own is not None:
        policy = {"iterations": own.iterations, "tolerance": own.tolerance,
                  "max_iterations": own.max_iterations}
    if cfg.iterations is not None:
        policy["iterations"] = cfg.iterations
    return ReducedSettings(method=method, cubature="clusters" if eig else "all_tets",
                           gap_correction=eig and cfg.correction == "gap", **policy)


def _build(case: BenchCase, cfg: Configuration, rs: ReducedSettings, file: Path | None):
    ch = case.character
    t0 = time.perf_counter()
    if file is None:
        sub = build_subspace(ch.mesh, ch.J, ch.settings, cfg.spec(), ch.material)
    else:
        sub = load_subspace(file, cfg.name, ch.mesh)
    if cfg.check and sub.kron:
        solver = CheckedReducedSolver(ch.mesh, ch.material, ch.J, ch.settings, sub, rs,
                                      FullCheck(every=cfg.check, correct=True))
    else:
        solver = ReducedSolver(ch.mesh, ch.material, ch.J, ch.settings, sub, rs)
    render = RenderMap(sub, ch.embedding, np.float32)
    return sub, solver, render, time.perf_counter() - t0


def _run(case: BenchCase, solver: ReducedSolver, render: RenderMap) -> tuple:
    """One pass over the frames: solve ms (F,), with-map ms (F,), render (F, r, 3),
    iterations (F,), converged frames, largest constraint residual, the full-space
    check's indicators (checked frames) and seconds."""
    ch = case.character
    F = case.n_frames
    P = case.rig_params
    solve_ms, total_ms = np.empty(F), np.empty(F)
    frames, its, converged, residual, checks, full_s = [], [], 0, 0.0, [], 0.0
    if P is not None:
        solver.reset(rig_params=P[0])
    else:
        solver.reset(ch.rig_displacement(0))
    for i in range(F):
        arg = {"rig_params": P[i]} if P is not None else {"u_r": ch.rig_displacement(i)}
        t0 = time.perf_counter()
        fr = solver.advance(**arg)
        t1 = time.perf_counter()
        du = render(fr.z)
        t2 = time.perf_counter()
        solve_ms[i], total_ms[i] = 1e3 * (t1 - t0), 1e3 * (t2 - t0)
        frames.append(du)
        its.append(fr.iterations)
        converged += bool(fr.converged)
        residual = max(residual, solver.constraint_residual(fr.z))
        if fr.indicator is not None:
            checks.append(fr.indicator)
            full_s += fr.full_seconds
    return (solve_ms, total_ms, np.array(frames, dtype=float), its, converged, residual,
            checks, full_s)


def _rig_args(case: BenchCase) -> list:
    P = case.rig_params
    if P is not None:
        return [{"rig_params": P[i]} for i in range(case.n_frames)]
    return [{"u_r": case.character.rig_displacement(i)} for i in range(case.n_frames)]


def run_configuration(case: BenchCase, cfg: Configuration, ref_render: np.ndarray,
                      repeats: int, workdir: Path, ref_u_c: np.ndarray | None = None) -> dict:
    """The row of one configuration (see the module docstring); with the reference's
    sim-vertex ``ref_u_c`` (F, n, 3), also the anatomy of its error
    (:func:`secondary.subspace.anatomy.anatomy`: ``floor``, ``one_step``,
    ``amplitude_ratio``, ``lag_frames``, ``err_aligned``) for cluster cubature.

    Raises
    ------
    ValueError
        The configuration does not fit the case (more modes than the constrained space
        allows, a material or integrator the reduced solve does not take).
    SimulationError
        The reduced solve blew up.
    """
    ch = case.character
    rs = reduced_settings(case, cfg)
    file = Path(workdir) / f"{cfg.name.replace(' ', '_')}.npz"
    build_s, load_s = [], []
    solve_best = total_best = None
    out = its = None
    converged, residual, runs, checks, full_s = 0, 0.0, 0, [], 0.0
    for _ in range(max(1, repeats)):
        sub, solver, render, seconds = _build(case, cfg, rs, None)
        build_s.append(seconds)
        save_subspace(sub, file, key=cfg.name)
        *_, seconds = _build(case, cfg, rs, file)
        load_s.append(seconds)
        solve_ms, total_ms, out, its, converged, r, checks, full_s = _run(case, solver, render)
        residual = max(residual, r)
        runs += 1
        solve_best = solve_ms if solve_best is None else np.minimum(solve_best, solve_ms)
        total_best = total_ms if total_best is None else np.minimum(total_best, total_ms)
        if np.median(solve_ms) > SLOW_MS:
            break
    file.unlink(missing_ok=True)
    parts = {}
    if ref_u_c is not None and sub.kron and not cfg.check:
        plain = ReducedSolver(ch.mesh, ch.material, ch.J, ch.settings, sub, rs)
        render64 = RenderMap(sub, ch.embedding, np.float64)
        parts = anatomy(plain, _rig_args(case), ref_u_c, render64, reduced_render=out,
                        E=ch.embedding)
    if cfg.check:
        parts["checked_frames"] = len(checks)
        parts["check_indicator_max"] = float(max(checks)) if checks else None
        parts["check_full_s_per_frame"] = full_s / max(case.n_frames, 1)
    return {"config": cfg.name, "type": cfg.type, "modes": cfg.modes,
            "constraint": cfg.constraint if cfg.type == "skinning_eigenmodes" else None,
            "clusters": sub.n_clusters if sub.kron else None,
            "reduced_coordinates": int(sub.dim), "solve": rs.as_dict(),
            "rig_input": "parameters" if case.rig_params is not None else "displacement",
            "precompute_s": float(min(build_s)), "cached_precompute_s": float(min(load_s)),
            **frame_times(solve_best, total_best), "runs": runs,
            "iterations_mean": float(np.mean(its)), "iterations_max": int(max(its)),
            "converged_frames": int(converged), "frames": case.n_frames,
            **render_error(out, ref_render, ch.render_size),
            "max_constraint_residual": float(residual),
            "render_map_bytes": int(render.nbytes), **parts}


SUBSPACE_HEADER = ("  subspace     coords     K   pre s  cached s  solve ms med/p90   "
                   "+map ms med/p90   its      err   err10  maxdev   floor  1step    amp  lag")


def subspace_header(width: int = 12) -> str:
    """The subspace table's header, its first column ``width`` wide."""
    return f"  {'subspace':{width}s}" + SUBSPACE_HEADER[14:]


def subspace_line(r: dict, width: int = 12) -> str:
    """One row of the subspace table, its name ``width`` wide."""
    k = "-" if r["clusters"] is None else str(r["clusters"])
    return (f"  {r['config']:{width}s} {r['reduced_coordinates']:6d} {k:>5s} "
            f"{r['precompute_s']:7.2f} {r['cached_precompute_s']:8.3f}  "
            f"{r['ms_solve_median']:7.2f} / {r['ms_solve_p90']:6.2f}  "
            f"{r['ms_with_map_median']:7.2f} / {r['ms_with_map_p90']:6.2f} "
            f"{r['iterations_mean']:5.1f} {r['err']:8.3f} {r['err_first_10_frames']:7.3f} "
            f"{r['max_deviation_over_size']:7.4f}" + _anatomy_cells(r))


def _anatomy_cells(r: dict) -> str:
    if "floor" not in r:
        return ""
    return (f" {r['floor']:7.3f} {r['one_step']:6.3f} {r['amplitude_ratio']:6.3f} "
            f"{r['lag_frames']:4d}")


def failure_row(cfg: Configuration, err: Exception) -> dict:
    """What a configuration that could not run says."""
    kind = "blew up" if isinstance(err, SimulationError) else "skipped"
    return {"config": cfg.name, "type": cfg.type, "modes": cfg.modes,
            "clusters": cfg.clusters, "constraint": cfg.constraint, "method": cfg.method,
            "iterations": cfg.iterations, "status": kind, "message": str(err)}
