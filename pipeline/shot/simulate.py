"""The simulation step every shot shares: a character ready to simulate, and its solve.

Both kinds of input go through the same path: each character becomes a
:class:`SimCharacter` (a tet mesh in metres, a rig Jacobian, per-frame rig
displacements of the sim vertices, the embedding of the render vertices), then
:func:`simulate` steps a :class:`secondary.Solver` over the frames. The shot runners
(:mod:`pipeline.shot.usd_shot`, :mod:`pipeline.shot.reference_shot`) build the characters and write the
render points ``primary + embedding @ u_c``.
"""

from __future__ import annotations

import contextlib
import logging
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse as sp

from secondary.newton import NewtonSettings
from secondary.interventions import rig_cut_note
from secondary.solver import SimulationError, Solver, SolverSettings
from secondary.stepping import FrameSolver
from secondary.tetmesh import TetMesh

from ..config.shot import CharacterConfig, MaterialConfig, ShotConfig
from ..errors import InputError, NumericalError, problems_error
from ..output.report import CharacterReport
from ..output.signals import Terminated, signals_unwrapped
from . import initial_state as startup
from .fast_path import simulate_fast, uses_fast_path
from .initial_state import ShotSolverSettings
from ..physics.constraint_rows import dropped_rows_warning
from ..physics.stiffness import stiffness_warning

__all__ = ["SimCharacter", "Simulated", "solver_settings", "make_solver", "setup_warnings",
           "simulate", "STANDARD_GRAVITY"]

log = logging.getLogger(__name__)

#: standard gravity, m/s^2, for ``gravity: true`` (along -up)
STANDARD_GRAVITY = 9.80665


@dataclass
class SimCharacter:
    """One character, ready to simulate.

    Attributes
    ----------
    prim : str
        Its name in the report (the mesh prim path).
    mesh : TetMesh
        Sim mesh at rest, metres.
    material : Material
    J : (3n, p) sparse
        Rig Jacobian on the sim vertices.
    rig_displacement : callable
        ``rig_displacement(i) -> (3n,)`` for frame index ``i`` of ``frames``.
    frames : (F,) float
        Time codes simulated.
    embedding : (r, n) sparse
        Render vertices from sim vertices.
    render_size : float
        Bounding-box diagonal of the render surface at rest (metres).
    settings : SolverSettings
    info : dict
        Extra facts for the report (sim mesh size, material).
    warnings : list of str
        Said in the report before the frames' warnings (defaults that were changed).
    subspace : SubspaceConfig or None
        The modal reduction asked for (None: the full space).
    subspace_cache : Path or None
        The folder of the subspace's precompute cache (:func:`pipeline.physics.subspace.cache_dir`);
        None keeps it in memory.
    handle_names : tuple of str
        The rig's handles or joints in J's column order (named in warnings).
    finer_mesh : str or None
        What to change on the sim mesh when it is too coarse for the rig (said in the
        dropped-rows warning); None: nothing to say.
    config_path : Path or None
        The shot config, named in the errors of the solver's setup (None in memory).
    contact : ContactSetup or None
        The character's contact (:mod:`pipeline.physics.contact`); None: no contact
        term, and the solve is exactly the one without contact.
    """

    prim: str
    mesh: TetMesh
    material: object
    J: object
    rig_displacement: Callable[[int], np.ndarray]
    frames: np.ndarray
    embedding: sp.csr_matrix
    render_size: float
    settings: SolverSettings
    info: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    subspace: object = None
    subspace_cache: object = None
    handle_names: tuple = ()
    finer_mesh: str | None = None
    #: the shot config the character comes from (named in errors; None in memory)
    config_path: object = None
    #: ``rig_parameters(i) -> (p,)`` with ``X + rig_displacement(i) = J p`` (UsdSkel
    #: skinning transforms, a reference scene's handles); None for a point cache. A
    #: subspace's fast path steps from them (:mod:`pipeline.shot.fast_path`).
    rig_parameters: Callable[[int], np.ndarray] | None = None
    #: precompute to save in the subspace's cache with it (the render points' embedding,
    #: :mod:`pipeline.physics.embedding_cache`): ``save()`` callables
    pending_saves: list = field(default_factory=list)
    contact: object = None   # pipeline.physics.contact.ContactSetup; None: no contact

@dataclass
class Simulated:
    """A character's simulated frames (:func:`simulate`).

    Attributes
    ----------
    report : CharacterReport
    solver : FrameSolver
    u_c : (F, n, 3) float or None
        The sim vertices' secondary displacement (m): the full path. None on the fast
        path of a subspace, which never forms it.
    render : (F, r, 3) float32 or None
        The render vertices' secondary displacement (m, mask applied): the fast path.
    """

    report: CharacterReport
    solver: object
    u_c: np.ndarray | None = None
    render: np.ndarray | None = None

    def render_displacements(self, embedding) -> np.ndarray:
        """(F, r, 3) the render vertices' secondary displacement per frame (m):
        ``embedding @ u_c`` frame by frame on the full path."""
        if self.render is not None:
            return self.render
        return np.stack([embedding @ u for u in self.u_c])


def solver_settings(char: CharacterConfig, shot: ShotConfig, time_step: float,
                    material: MaterialConfig, leaking: bool, rest_shape: str,
                    up=(0.0, 1.0, 0.0)) -> SolverSettings:
    """SolverSettings from a character's config and its resolved material."""
    gravity = char.gravity
    if gravity == "down":
        gravity = tuple(-STANDARD_GRAVITY * np.asarray(up, dtype=float))
    model = material.model
    density = material.density
    newton = {} if shot.solver.max_iterations is None else {
        "max_iterations": shot.solver.max_iterations}  # unset: Newton's own, larger cap
    _check_max_time_step(char, shot, time_step)
    return ShotSolverSettings(
        time_step=time_step, substeps=char.substeps, max_substeps=char.max_substeps,
        newton=NewtonSettings(tolerance=shot.solver.tolerance,
                              reuse_factorization=shot.solver.reuse_factorization,
                              inversion_aware=model == "neohookean", **newton),
        linear_solver=shot.solver.linear_solver, threads=shot.solver.threads, density=density,
        momentum_leaking=leaking, rest_shape=rest_shape, gravity=gravity,
        mass_damping=char.damping[0], stiffness_damping=char.damping[1],
        integrator=char.integrator, max_time_step=char.max_time_step, rig_cut=char.rig_cut,
        preroll=char.preroll, initial_velocity=char.initial_velocity)


def _check_max_time_step(char: CharacterConfig, shot: ShotConfig, time_step: float) -> None:
    """Refuse a ``max_time_step`` that asks for more substeps a frame than
    ``max_substeps`` allows (1e-300 s would be about 4e298 substeps at 24 fps: the run
    would never leave its first frame), naming both keys."""
    if char.max_time_step is None:
        return
    ratio = float(time_step) / char.max_time_step
    needed = math.ceil(ratio * (1.0 - 1e-12)) if math.isfinite(ratio) else ratio
    if needed > char.max_substeps:
        where = f"{char.prim}: max_time_step" if char.prim else "max_time_step"
        fix = f"max_time_step to at least {time_step / char.max_substeps:.4g} s"
        if needed <= 1024:
            fix = f"max_substeps to at least {needed}, or {fix}"
        raise InputError(
            f"max_time_step {char.max_time_step:g} s asks for {needed:.4g} substeps a frame "
            f"of {time_step:.4g} s, more than max_substeps ({char.max_substeps}): raise "
            f"{fix}", shot.path, where)


def make_solver(ch: SimCharacter, save_cache: bool = True) -> tuple[FrameSolver, dict | None]:
    """The character's solver and what the report says of its subspace (None in the
    full space): a :class:`secondary.Solver` (everything before the first frame: mass,
    constraint, linear solver), or with ``ch.subspace`` a
    :class:`secondary.subspace.ReducedSolver` (its precompute loaded from the cache or
    built, and cached unless ``save_cache`` is False); :class:`InputError` naming the
    prim if the solver refuses its settings."""
    if ch.subspace is not None:
        try:
            return _make_reduced_solver(ch, save_cache)
        except InputError as err:
            if err.path is None and ch.config_path is not None:
                raise InputError(err.message, ch.config_path, err.key) from None
            raise
    try:
        return Solver(ch.mesh, ch.material, ch.J, ch.settings), None
    except ValueError as err:
        raise InputError(str(err), ch.config_path, key=ch.prim) from None


def _make_reduced_solver(ch: SimCharacter, save_cache: bool = True) -> tuple[FrameSolver, dict]:
    from ..physics.subspace import make_reduced_solver, subspace_problems

    problems = subspace_problems(ch.mesh, ch.material, ch.settings, ch.subspace)
    if problems:
        raise problems_error(problems, ch.config_path, ch.prim)
    cfg, chosen, setup = ch.subspace, None, None
    if cfg.error is not None:
        from ..physics.subspace import choose_by_error

        cfg, chosen, setup = choose_by_error(
            ch.prim, ch.mesh, ch.material, ch.J, ch.settings, cfg, ch.rig_displacement,
            len(ch.frames), ch.embedding, ch.subspace_cache, save=save_cache)
    if setup is None:  # not built by the calibration (a reused choice, or no budget)
        setup = make_reduced_solver(ch.prim, ch.mesh, ch.material, ch.J, ch.settings,
                                    cfg, ch.subspace_cache, save=save_cache)
    info = setup.info if chosen is None else setup.info | {"chosen_by_error": chosen}
    if save_cache:
        for save in ch.pending_saves:
            save()
        ch.pending_saves = []
    return setup.solver, info


def setup_warnings(ch: SimCharacter, solver: FrameSolver) -> list:
    """What the report says about the setup before any frame (``secondary check`` says
    it too)."""
    out = []
    c = solver.constraint
    if c.dropped:
        out.append(dropped_rows_warning(ch.J, solver.leaking, int(c.dropped), int(c.n_rows),
                                        ch.handle_names, ch.finer_mesh))
    return out


def simulate(ch: SimCharacter, progress: Callable | None = None, checkpoint=None) -> Simulated:
    """Step a solver over every frame of ``ch``: a :class:`Simulated`.

    A subspace of skinning eigenmodes runs the fast path (:mod:`pipeline.shot.fast_path`:
    ``Simulated.render``), anything else the full path (``Simulated.u_c``).

    With a :class:`pipeline.output.checkpoint.ShotCheckpoint`, the frames it saved for this
    character are restored instead of simulated, and the run saves every
    ``checkpoint.every`` frames and after its last frame (dropping the solver's reused
    factorisation at each save, as a resumed run does: the same bits either way).

    Raises
    ------
    NumericalError
        When a frame cannot be simulated even with the most substeps.
    """
    solver, subspace_info = make_solver(ch)
    if ch.contact is not None:
        try:
            solver.attach_contact(ch.contact.potential(ch.render_size))
        except ImportError as err:
            raise InputError(str(err), key=f"{ch.prim}: contact") from None
    extra = {} if subspace_info is None else {"subspace": subspace_info}
    rep = CharacterReport(ch.prim, linear_solver=solver.backend,
                          constraint_rows=int(solver.constraint.Q.shape[1]),
                          constraint_rows_dropped=int(solver.constraint.dropped),
                          **ch.info, **extra)
    rep.warnings.extend(ch.warnings)
    rep.warnings.extend(setup_warnings(ch, solver))
    n = ch.mesh.n_vertices
    F = len(ch.frames)
    fast = uses_fast_path(solver)
    restored = checkpoint.restore(ch.prim, ch.frames) if checkpoint is not None else None
    if restored is not None:
        shape = (solver.subspace.dim // 3, 3) if fast else (n, 3)
        restored = _usable(restored, solver, ch, checkpoint, shape)
    if checkpoint is not None:
        rep.warnings.extend(checkpoint.warnings_for(ch.prim))
    if fast:
        if restored is not None:
            rep.restore_frames(restored.report)
        current = [ch.frames[0]]
        with _stop_logged(ch, checkpoint, lambda: current[0]):
            render, _ = simulate_fast(ch, solver, rep, progress, checkpoint, restored,
                                      current)
        _finish_report(ch, rep)
        return Simulated(rep, solver, render=render)
    out = np.empty((F, n, 3))
    start = 0
    if restored is not None:
        start = restored.done
        out[:start] = restored.u_c
        rep.restore_frames(restored.report)
        if start < F:
            log.info("%s: resumed from the checkpoint after frame %g", ch.prim,
                     ch.frames[start - 1])
        if progress is not None:
            progress(start, F)
    t = ch.frames[start] if start < F else None
    with _stop_logged(ch, checkpoint, lambda: t):
        for i in range(start, F):
            t = ch.frames[i]
            try:
                if ch.contact is not None:  # this frame's render surface and colliders
                    solver.contact.set_frame(*ch.contact.frame(i))
                u_r = _start_or_restart(solver, ch, i, first=i == 0)
                res = solver.step(u_r)
            except SimulationError as err:
                raise NumericalError(f"{ch.prim}: frame {t:g}: {err}") from None
            u = res.u_c.reshape(n, 3)
            render_u = ch.embedding @ u
            disp = float(np.max(np.linalg.norm(render_u, axis=1))) / ch.render_size \
                if len(render_u) else 0.0
            rep.add(t, res, disp)
            out[i] = u
            done = i + 1
            if checkpoint is not None and (checkpoint.due(done) or done == F):
                checkpoint.save(ch.prim, ch.frames[:done], out[:done], rep.frame_records(),
                                solver.get_state())
                if done < F:
                    solver.drop_factorization()
            if progress is not None:
                progress(done, F)
    _finish_report(ch, rep)
    return Simulated(rep, solver, u_c=out)


def _finish_report(ch: SimCharacter, rep: CharacterReport) -> None:
    """The shot-wide warnings of a character's frames: the subspace check's budget and
    the stiffness."""
    budget = getattr(ch.subspace, "error", None) if ch.subspace is not None else None
    flagged = [(t, v) for t, v in zip(rep.frame_numbers, rep.subspace_indicator)
               if v is not None and budget is not None and v > budget]
    if flagged:
        t, v = max(flagged, key=lambda tv: tv[1])
        rep.warnings.append(
            f"the full-space check puts {len(flagged)} frame(s) outside the subspace's error "
            f"budget {budget:g} (worst: frame {t:g}, {v:.3g} of the motion in one frame; "
            "per frame: 'subspace_indicator'): more modes or clusters, or check_correct")
    note = stiffness_warning(rep.secondary_displacement, ch.info.get("material", {}),
                             ch.render_size, ch.settings.time_step)
    if note:
        rep.warnings.append(note)


def _usable(restored, solver: FrameSolver, ch: SimCharacter, checkpoint, shape):
    """``restored`` with the solver set to its state, or None (the checkpoint's part for
    this character discarded) when its frames (``shape`` each: the sim vertices'
    displacements, or a subspace's reduced coordinates) or state do not fit the solver."""
    if restored.u_c.shape[1:] != tuple(shape):
        what = "sim vertices" if shape[0] == ch.mesh.n_vertices else "reduced coordinates"
        checkpoint.discard(f"its frames hold {restored.u_c.shape[1]} rows, this solver's "
                           f"{what} {shape[0]}", ch.prim)
        return None
    if restored.done < len(ch.frames):
        try:
            solver.set_state(restored.state)
        except (KeyError, ValueError, TypeError, IndexError) as err:
            checkpoint.discard(f"its solver state does not fit ({type(err).__name__}: "
                               f"{err})", ch.prim)
            return None
    return restored


def _start_or_restart(solver: FrameSolver, ch: SimCharacter, i: int, first: bool) -> np.ndarray:
    """Frame ``i``'s rig displacement, after starting the solver there (the first frame)
    or restarting it (a rig cut: see :mod:`pipeline.shot.initial_state`)."""
    u_r = ch.rig_displacement(i)
    cut = ch.settings.rig_cut
    F = len(ch.frames)
    if first:
        startup.start(solver, ch.settings, ch.rig_displacement, i, F)
    elif cut is not None and (jump := solver.rig_jump(u_r)) > cut:
        note = rig_cut_note(jump, cut, startup.describe(ch.settings))
        startup.start(solver, ch.settings, ch.rig_displacement, i, F, intervention="rig_cut",
                      note=note)
    return u_r


@contextlib.contextmanager
def _stop_logged(ch: SimCharacter, checkpoint, frame: Callable):
    """Within the block, SIGTERM (also where a compiled kernel's call wrapped it:
    :func:`signals_unwrapped`) raises :class:`Terminated` after the log line naming
    ``frame()``, the frame it stopped in."""
    try:
        with signals_unwrapped():
            yield
    except Terminated:
        _log_terminated(ch, frame(), checkpoint)
        raise


def _log_terminated(ch: SimCharacter, frame, checkpoint) -> None:
    """The log line of a run that SIGTERM stops."""
    if checkpoint is None:
        log.warning("%s: SIGTERM at frame %g: stopping; no checkpoint (rerun with "
                    "--checkpoint-every to resume long shots)", ch.prim, frame)
        return
    span = checkpoint.span()
    saved = f"frame {span[1]:g}" if span else "no frame yet"
    log.warning("%s: SIGTERM at frame %g: stopping; the checkpoint %s is kept (%s saved): "
                "rerun the same command to resume", ch.prim, frame, checkpoint.path, saved)
