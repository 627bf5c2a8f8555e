"""A character's reduced subspace: built once, cached on disk, never trusted blindly.

The precompute of a subspace (eigenmodes, clusters) depends on the sim mesh, the rig's
Jacobian, the material (and any per-element stiffness), the mass type and density,
momentum leaking, the subspace's own parameters and the code's version. All of them go
into one sha256 key; the file is ``<cache>/<prim>-<key>.npz``, where ``<cache>`` is the
config's ``subspace.cache``, else ``$SECONDARY_CACHE``, else ``.secondary_cache`` beside
the output; with no output (the in-process API, :mod:`pipeline.api`) and neither of the
first two, the subspace stays in memory. A file whose key, format, digest or shapes do not match (stale, foreign,
truncated or corrupt) is rebuilt and rewritten, never used (:mod:`secondary.subspace.storage`).
"""

from __future__ import annotations

import json
import logging
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from secondary.subspace import ReducedSettings, ReducedSolver, SubspaceSpec, build_subspace
from secondary.subspace.full_check import CheckedReducedSolver, FullCheck
from secondary.subspace.storage import FORMAT, SubspaceCacheError, load_subspace, save_subspace

from ..config.shot import SubspaceConfig
from ..errors import InputError
from ..files.atomic import atomic_file, write_text_atomic
from ..files.digest import value_digest
from ..output.versions import tool_version

__all__ = ["CACHE_ENV", "cache_dir", "subspace_key", "make_reduced_solver", "ReducedSetup",
           "subspace_problems"]

log = logging.getLogger(__name__)

#: the environment variable naming the cache folder (when the config names none)
CACHE_ENV = "SECONDARY_CACHE"
#: the cache folder's name beside the output when neither the config nor the
#: environment names one
DEFAULT_CACHE_NAME = ".secondary_cache"


def cache_dir(cfg: SubspaceConfig, output) -> Path | None:
    """Where a character's subspace is cached (see the module docstring); None (kept in
    memory) when neither the config nor the environment names a folder and there is no
    output (the in-process API)."""
    if cfg.cache is not None:
        return Path(cfg.cache)
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    if output is None:
        return None
    return Path(output).resolve().parent / DEFAULT_CACHE_NAME


def subspace_key(mesh, J, material, settings, spec: SubspaceSpec) -> str:
    """sha256 of everything a subspace's precompute depends on."""
    return value_digest(FORMAT, tool_version(), mesh.X, mesh.T, J, material,
                        np.asarray(settings.density, dtype=float), settings.mass,
                        bool(settings.momentum_leaking), spec)


def _file_name(prim: str, key: str) -> str:
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", prim.strip("/")) or "character"
    return f"{stem}-{key[:20]}.npz"


@dataclass
class ReducedSetup:
    """What the report says about a character's subspace."""

    solver: ReducedSolver
    info: dict


def _spec(cfg: SubspaceConfig, n_tets: int) -> SubspaceSpec:
    clusters = cfg.clusters if cfg.clusters is not None else n_tets
    return SubspaceSpec(type=cfg.type, modes=cfg.modes, clusters=min(clusters, n_tets),
                        full_modes=cfg.full_modes)


def _reduced_settings(cfg: SubspaceConfig, material) -> ReducedSettings:
    clusters = cfg.type == "skinning_eigenmodes"
    method = cfg.method
    if method is None:
        method = "local_global" if clusters and type(material).__name__ == "ARAP" else "newton"
    return ReducedSettings(method=method, cubature="clusters" if clusters else "all_tets",
                           iterations=cfg.iterations, tolerance=cfg.tolerance,
                           max_iterations=cfg.max_iterations,
                           gap_correction=getattr(cfg, "cubature_correction", "gap") == "gap")


def _solver(mesh, material, J, settings, sub, cfg: SubspaceConfig):
    """The reduced solver of ``cfg``: with its full-space check when ``check_every``."""
    rs = _reduced_settings(cfg, material)
    every = getattr(cfg, "check_every", 0)
    if every and sub.kron:
        return CheckedReducedSolver(mesh, material, J, settings, sub, rs,
                                    FullCheck(every=every, correct=cfg.check_correct))
    return ReducedSolver(mesh, material, J, settings, sub, rs)


def subspace_problems(mesh, material, settings, cfg: SubspaceConfig) -> list:
    """Every setting of a character that a subspace cannot run with, found before
    anything is built: a list of ``(key, message)`` (the character's key), empty when
    none. What only building the subspace can tell (fewer modes than asked for on this
    mesh and rig) is said by :func:`make_reduced_solver`."""
    out = []
    tet = getattr(mesh, "element_kind", "tet") == "tet"
    if not tet:
        out.append(("sim_mesh", "a subspace needs a tet sim mesh (mass_spring surfaces run "
                                "in the full space): remove 'subspace'"))
    if getattr(settings, "initial_velocity", "rest") == "rig":
        out.append(("initial_velocity", "the reduced solve starts at rest: use 'preroll' "
                                        "instead of initial_velocity 'rig' with a subspace"))
    if settings.integrator != "backward_euler":
        out.append(("integrator", f"the reduced solve integrates with backward Euler only, "
                                  f"not {settings.integrator!r}: leave 'integrator' out (or "
                                  "remove 'subspace')"))
    if tet and cfg.method == "local_global" and type(material).__name__ != "ARAP":
        out.append(("subspace.method", "local_global steps need the arap material model: "
                                       "use method 'newton' (or leave it out)"))
    if tet and cfg.error is None:
        # upper bounds of the reduced space: a scalar weight per sim vertex for
        # skinning eigenmodes, three displacements per vertex for linear modes
        most = mesh.n_vertices * (1 if cfg.type == "skinning_eigenmodes" else 3)
        if cfg.modes > most:
            out.append(("subspace.modes", f"{cfg.modes} modes asked for, but this sim mesh "
                                          f"of {mesh.n_vertices} vertices has fewer than "
                                          f"{most + 1}: ask for fewer, or a finer sim_mesh"))
    return out


def make_reduced_solver(prim: str, mesh, material, J, settings, cfg: SubspaceConfig,
                        folder: Path | None, save: bool = True) -> ReducedSetup:
    """Load the character's subspace from the cache (or build and cache it) and return
    its :class:`ReducedSolver` with what the report says of it.

    ``folder`` None keeps the subspace in memory only; ``save`` False reads the cache
    but never writes it (``secondary check``, which writes nothing).

    Raises
    ------
    InputError
        Naming the prim, when the subspace cannot be built for these settings.
    """
    spec = _spec(cfg, mesh.n_tets)
    key = subspace_key(mesh, J, material, settings, spec)
    t0 = time.perf_counter()
    sub, status = None, "built"
    path = None if folder is None else Path(folder) / _file_name(prim, key)
    if path is not None and path.exists():
        try:
            sub = load_subspace(path, key, mesh)
            status = "loaded"
        except SubspaceCacheError as err:
            log.warning("%s: %s", prim, err)
            status = "rebuilt (the cached file was not usable)"
    try:
        if sub is None:
            sub = build_subspace(mesh, J, settings, spec, material)
        solver = _solver(mesh, material, J, settings, sub, cfg)
    except ValueError as err:
        raise InputError(f"the subspace cannot be built: {err}", key=f"{prim}: subspace") \
            from None
    if path is not None and status != "loaded" and not save:
        status += "; not cached"
    elif path is not None and status != "loaded":
        try:
            with atomic_file(path, "wb") as f:
                save_subspace(sub, f, key)
        except OSError as err:  # a read-only cache slows later runs, it does not fail this one
            log.warning("%s: could not write the subspace cache %s: %s", prim, path, err)
            status += "; not cached"
    seconds = time.perf_counter() - t0
    info = solver.describe() | {"cache": status, "cache_file": None if path is None
                                else str(path), "key": key, "precompute_s": round(seconds, 4)}
    return ReducedSetup(solver=solver, info=json.loads(json.dumps(info, default=_plain)))


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    return str(value)


#: the configurations ``subspace: {error: ...}`` tries, cheapest first: (modes, clusters)
#: for skinning eigenmodes (modes alone for linear modes)
CANDIDATES = ((4, 20), (8, 50), (16, 100), (32, 200), (64, 400))
#: Newton's tolerance of the full-space calibration solve (fraction of the body's size)
CALIBRATION_TOLERANCE = 1e-8


def _render_error(E, U, ref) -> float:
    """``sqrt(sum_f |E u_f - E ref_f|^2 / sum_f |E ref_f|^2)`` over the frames."""
    num = sum(float(np.sum((E @ (u - r)) ** 2)) for u, r in zip(U, ref))
    den = sum(float(np.sum((E @ r) ** 2)) for r in ref)
    return float(np.sqrt(num / den)) if den > 0 else 0.0


def _run(solver, rig_displacement, frames: int):
    solver.reset(rig_displacement(0))
    n = solver.mesh.n_vertices
    return [solver.step(rig_displacement(i)).u_c.reshape(n, 3) for i in range(frames)]


def choose_by_error(prim: str, mesh, material, J, settings, cfg: SubspaceConfig,
                    rig_displacement, n_frames: int, embedding, folder: Path | None,
                    save: bool = True):
    """The smallest configuration whose error against the full solve stays within
    ``cfg.error`` on the first ``cfg.calibration_frames`` frames.

    The error is the one ``secondary bench`` reports, on the render vertices:
    ``sqrt(sum_f |u_c,f - u_c,f^ref|^2 / sum_f |u_c,f^ref|^2)``. The choice is cached in
    the subspace folder (keyed by everything the calibration depends on, including the
    rig's motion over the window), so later runs of the shot reuse it without
    calibrating (``save`` False: reused but never written). Where no candidate meets
    the budget the most accurate is taken and the returned note says so.

    Returns
    -------
    (SubspaceConfig with ``modes``/``clusters`` set and ``error`` None, info dict,
    the chosen :class:`ReducedSetup` when it was built here, else None)
    """
    from dataclasses import replace

    from secondary import Solver

    frames = min(cfg.calibration_frames, n_frames)
    key = value_digest("choice/1", tool_version(), mesh.X, mesh.T, J, material,
                       settings.density, settings.mass, bool(settings.momentum_leaking),
                       settings.rest_shape, settings.time_step, cfg.type, cfg.error, frames,
                       [rig_displacement(i) for i in range(frames)],
                       # full modes in the key only when asked for (older keys stay)
                       *([("full_modes", cfg.full_modes)] if cfg.full_modes else []))
    path = None if folder is None else Path(folder) / _file_name(prim, "choice-" + key)
    path = None if path is None else path.with_suffix(".json")
    if path is not None and path.exists():
        try:
            saved = json.loads(path.read_text())
            if saved.get("key") == key:
                chosen = replace(cfg, modes=int(saved["modes"]), clusters=saved["clusters"],
                                 error=None)
                return chosen, saved["info"] | {"choice": "reused from " + str(path)}, None
        except (OSError, ValueError, KeyError, TypeError):
            pass  # a damaged choice file: calibrate again
    t0 = time.perf_counter()
    full_settings = replace(settings, newton=replace(settings.newton,
                                                     tolerance=CALIBRATION_TOLERANCE))
    try:
        ref = _run(Solver(mesh, material, J, full_settings), rig_displacement, frames)
    except ValueError as err:
        raise InputError(f"calibration: {err}", key=f"{prim}: subspace.error") from None
    tried, best = [], None
    for modes, clusters in CANDIDATES:
        trial = replace(cfg, modes=modes, error=None,
                        clusters=clusters if cfg.type == "skinning_eigenmodes" else None)
        setup = make_reduced_solver(prim, mesh, material, J, settings, trial, folder, save)
        err = _render_error(embedding, _run(setup.solver, rig_displacement, frames), ref)
        tried.append({"modes": modes, "clusters": trial.clusters, "error": round(err, 6)})
        if best is None or err < best[1]:
            best = (trial, err, setup)
        if err <= cfg.error:
            break
    chosen, err, setup = best
    info = {"error_budget": cfg.error, "calibration_frames": frames,
            "calibration_error": round(err, 6), "tried": tried,
            "calibration_s": round(time.perf_counter() - t0, 3),
            "met": err <= cfg.error,
            "note": "the error is measured on the calibration window; over a whole shot it "
                    "can be larger"}
    if path is not None and save:
        try:
            write_text_atomic(path, json.dumps({"key": key, "modes": chosen.modes,
                                                "clusters": chosen.clusters, "info": info}))
        except OSError as err_:
            log.warning("%s: could not write the subspace choice %s: %s", prim, path, err_)
    return chosen, info | {"choice": "calibrated"}, setup
