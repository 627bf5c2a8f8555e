"""Shots whose input is a reference scene of the Complementary Dynamics release (``.json``).

The scene runs through the same path as a USD shot (a :class:`SimCharacter`, then
:func:`simulate`), with the reference implementation's conventions where its scenes
need them: normalised units (the mesh centred on its bounding box and divided by its
largest coordinate), ARAP stiffness ``k = lambda``, lumped mass with density 1000, its
own tets, handles, weights and animation, and momentum leaking on (unless the config
says ``momentum_leaking: false``). The output is a USD cache of the render surface
(embedded in the tets), in the files' original units, one time sample per frame.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from secondary.tetmesh import TetMesh

from .. import usd
from ..config.shot import TET_MODELS, MaterialConfig, ShotConfig
from ..errors import InputError
from ..reference.scene import read_reference_scene
from ..output.report import CharacterReport, finish_report
from .context import ShotRun
from ..physics.subspace import cache_dir
from ..physics.material import character_material
from .simulate import SimCharacter, simulate, solver_settings
from ..physics.embedding_cache import cached_embedding
from ..physics.stiffness import effective_range_error, material_range_error

__all__ = ["run_reference_shot", "reference_character", "ignored_keys", "IGNORED_KEYS"]

log = logging.getLogger(__name__)

#: character keys a reference scene does not use: it brings its own tets, handles,
#: weights and animation, and has one body with no prim of its own
IGNORED_KEYS = ("prim", "rig", "handles", "sim_mesh", "stiffness_map", "mask_map", "regions")

#: time codes per second of the written cache when the scene's dt is 0.01 s
def _fps(dt: float) -> float:
    return 1.0 / dt


def ignored_keys(shot: ShotConfig) -> list:
    """One warning for each key of the shot that a reference scene does not use."""
    raw = shot.raw if isinstance(shot.raw, dict) else {}
    out = []
    if "flatten" in raw:
        out.append("flatten is not used by a reference scene: its output is always a "
                   "standalone cache")
    chars = raw.get("characters") if isinstance(raw.get("characters"), list) else []
    if len(chars) > 1:
        extra = len(chars) - 1
        out.append(f"characters[1:] ({extra} {'entry' if extra == 1 else 'entries'}) are not "
                   "used: a reference scene has one body, and the first entry applies to it")
    entries = [("defaults", raw.get("defaults"))] + ([("characters[0]", chars[0])]
                                                     if chars else [])
    for where, entry in entries:
        if isinstance(entry, dict):
            for key in IGNORED_KEYS:
                if key in entry:
                    out.append(f"{where}.{key} is not used by a reference scene (it brings "
                               "its own tets, handles, weights and animation)")
    return out


def _material(shot: ShotConfig, char, scene) -> MaterialConfig:
    """The body's material: the config's keys over the scene's own."""
    base = MaterialConfig(model=scene.model, youngs_modulus=scene.youngs_modulus,
                          poisson_ratio=scene.poisson_ratio, density=1000.0)
    material_cfg = char.material.over(base)
    if material_cfg.model not in TET_MODELS:
        if char.material.model is None:
            raise InputError(f"unknown material model {scene.model!r}: a reference scene's "
                             f"model is one of {', '.join(TET_MODELS)} (or set "
                             "material.model in the shot config)", shot.input, "model")
        raise InputError(f"a reference scene simulates its own tets: material.model must be "
                         f"one of {', '.join(TET_MODELS)}, got {material_cfg.model!r}",
                         shot.path, "material.model")
    return material_cfg


def reference_character(shot: ShotConfig, scene=None):
    """The scene and its :class:`SimCharacter` for a reference-scene shot."""
    scene = scene or read_reference_scene(shot.input)
    usd.check_output_path(shot.output, shot.input)
    char = shot.characters[0] if shot.characters else shot.defaults
    if char.contact is not None:
        raise InputError("'contact' is not supported on reference scenes yet (their "
                         "normalised units have no render surface or up axis): remove it",
                         shot.path, "contact")
    material_cfg = _material(shot, char, scene)
    n_frames = scene.n_frames
    if shot.frames is None:
        first, last = 0, n_frames - 1
    else:
        first, last = int(shot.frames[0]), int(shot.frames[1])
        if first != shot.frames[0] or last != shot.frames[1] or first < 0 or last >= n_frames:
            raise InputError(f"frames must be whole numbers within [0, {n_frames - 1}] for "
                             f"this scene, got {list(shot.frames)}", *shot.frames_origin())
    frames = np.arange(first, last + 1, dtype=float)
    try:
        mesh = TetMesh(scene.X, scene.T)
    except ValueError as err:
        raise InputError(str(err), shot.input) from None
    leaking = True if char.momentum_leaking is None else char.momentum_leaking
    rest_shape = char.rest_shape or "rest"
    settings = solver_settings(char, shot, scene.dt, material_cfg, leaking, rest_shape)
    resolved = character_material(material_cfg, mesh=mesh, J=scene.J, settings=settings,
                                  time_step=scene.dt, config_path=shot.path,
                                  arap_modulus="lambda")
    material = resolved.material
    if resolved.stiffness_damping is not None:
        settings = replace(settings, stiffness_damping=resolved.stiffness_damping,
                           mass_damping=resolved.mass_damping)
    save_embedding = None
    if len(scene.render_vertices):
        cache = None if char.subspace is None else cache_dir(char.subspace, shot.output)
        emb, save_embedding = cached_embedding(scene.X, scene.T, scene.render_vertices,
                                               cache)
        E = emb.matrix
        render = scene.render_vertices
        faces = scene.render_faces
    else:  # no render surface: write the tet mesh's boundary
        E = sp.identity(mesh.n_vertices, format="csr")
        render = scene.X
        faces = mesh.surface_faces
    size = float(np.linalg.norm(render.max(axis=0) - render.min(axis=0)))
    bad = material_range_error(vars(material_cfg), size, scene.dt) or \
        effective_range_error(vars(material_cfg), resolved.effective, size, scene.dt,
                              "the dials")
    if bad is not None:
        raise InputError(bad[1] + " (a reference scene's lengths are normalised: its "
                         "largest coordinate is 1)", shot.path, bad[0])
    warnings = ignored_keys(shot) + resolved.warnings
    for w in warnings:  # said in the report (and by check and run)
        log.info("%s: %s", shot.path or shot.input, w)
    ch = SimCharacter(
        prim=f"/{usd.valid_prim_name(scene.name)}", mesh=mesh, warnings=warnings, material=material, J=scene.J,
        rig_displacement=lambda i: scene.rig_displacement(first + i), frames=frames,
        rig_parameters=lambda i: scene.rig_params(first + i),
        embedding=E, render_size=size, settings=settings, subspace=char.subspace,
        pending_saves=[save_embedding] if save_embedding else [],
        config_path=shot.path,
        subspace_cache=None if char.subspace is None else cache_dir(char.subspace, shot.output),
        info={"sim_mesh": {"vertices": mesh.n_vertices, "tets": mesh.n_tets},
              "material": material_cfg.report | {"arap_modulus": "lambda"}
              | resolved.mean_modulus,
              "units": "normalised (centre and scale of the reference implementation)"}
        | ({"material_effective": resolved.effective} if resolved.effective else {}))
    return scene, ch, faces


def run_reference_shot(shot: ShotConfig, progress_factory=None, run: ShotRun | None = None) -> dict:
    """Simulate a reference-scene shot and write its cache and report (``run``: see
    :class:`pipeline.shot.context.ShotRun`); returns the report."""
    run = run or ShotRun()
    scene, ch, faces = reference_character(shot)
    run.set_last_frame(shot, scene.n_frames - 1)
    n = ch.mesh.n_vertices
    enabled = (shot.characters[0] if shot.characters else shot.defaults).enabled
    solver_info = {}  # the settings of a simulated body only, as for a USD shot
    if enabled:
        solver_info = ch.settings.as_dict()
        progress = progress_factory(ch.prim) if progress_factory else None
        done = simulate(ch, progress, run.checkpoint)
        rep = done.report
        solver_info["linear_solver_backend"] = done.solver.backend
    else:  # the rig's motion alone, as a USD shot's character with enabled: false
        done = None
        rep = CharacterReport(ch.prim, enabled=False)
        rep.warnings.extend(ch.warnings)
        for t in ch.frames:
            rep.add_idle(t)
    points = np.empty((len(ch.frames), ch.embedding.shape[0], 3))
    if done is not None and done.u_c is None:  # the fast path: render displacements
        # the rig's render positions from p: kron(E, I_3) J, composed once
        EJ = (sp.kron(ch.embedding, sp.identity(3), format="csr") @ ch.J).tocsr()
        for i in range(len(ch.frames)):
            x = (EJ @ ch.rig_parameters(i)).reshape(-1, 3) + done.render[i]
            points[i] = scene.to_original_units(x)
    else:
        u_c = np.zeros((len(ch.frames), n, 3)) if done is None else done.u_c
        for i in range(len(ch.frames)):
            x = scene.X + ch.rig_displacement(i).reshape(n, 3) + u_c[i]
            points[i] = scene.to_original_units(ch.embedding @ x)
    fps = _fps(scene.dt)
    usd.write_mesh_cache(
        shot.output, f"{ch.prim}/render", points, faces, ch.frames,
        time_codes_per_second=fps, custom_data=run.layer_data(shot), publish_to=run.publish_to)
    return finish_report(shot, ch.frames, [rep], solver_info=solver_info,
                         extra=run.report_data(), pair=run.pair)

