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

import numpy as np

from secondary.tetmesh import TetMesh

from . import usd
from .config import MaterialConfig, ShotConfig
from .errors import InputError
from .refscene import read_reference_scene
from .report import finish_report
from .shotrun import ShotRun
from .simulate import SimCharacter, make_material, simulate, solver_settings
from .simmesh import embed

__all__ = ["run_reference_shot", "reference_character"]

#: time codes per second of the written cache when the scene's dt is 0.01 s
def _fps(dt: float) -> float:
    return 1.0 / dt


def reference_character(shot: ShotConfig, scene=None):
    """The scene and its :class:`SimCharacter` for a reference-scene shot."""
    scene = scene or read_reference_scene(shot.input)
    usd.check_output_path(shot.output, shot.input)
    char = shot.characters[0] if shot.characters else shot.defaults
    base = MaterialConfig(model=scene.model, youngs_modulus=scene.youngs_modulus,
                          poisson_ratio=scene.poisson_ratio, density=1000.0)
    material_cfg = char.material.over(base)
    material = make_material(material_cfg, arap_modulus="lambda")
    n_frames = scene.n_frames
    if shot.frames is None:
        first, last = 0, n_frames - 1
    else:
        first, last = int(shot.frames[0]), int(shot.frames[1])
        if first != shot.frames[0] or last != shot.frames[1] or first < 0 or last >= n_frames:
            raise InputError(f"frames must be whole numbers within [0, {n_frames - 1}] for "
                             f"this scene, got {list(shot.frames)}", shot.path, "frames")
    frames = np.arange(first, last + 1, dtype=float)
    try:
        mesh = TetMesh(scene.X, scene.T)
    except ValueError as err:
        raise InputError(str(err), shot.input) from None
    leaking = True if char.momentum_leaking is None else char.momentum_leaking
    rest_shape = char.rest_shape or "rest"
    settings = solver_settings(char, shot, scene.dt, material_cfg, leaking, rest_shape)
    if len(scene.render_vertices):
        E = embed(scene.X, scene.T, scene.render_vertices).matrix
        render = scene.render_vertices
        faces = scene.render_faces
    else:  # no render surface: write the tet mesh's boundary
        import scipy.sparse as sp

        E = sp.identity(mesh.n_vertices, format="csr")
        render = scene.X
        faces = mesh.surface_faces
    size = float(np.linalg.norm(render.max(axis=0) - render.min(axis=0)))
    ch = SimCharacter(
        prim=f"/{scene.name}", mesh=mesh, material=material, J=scene.J,
        rig_displacement=lambda i: scene.rig_displacement(first + i), frames=frames,
        embedding=E, render_size=size, settings=settings, subspace=char.subspace,
        info={"sim_mesh": {"vertices": mesh.n_vertices, "tets": mesh.n_tets},
              "material": {k: v for k, v in vars(material_cfg).items() if v is not None}
              | {"arap_modulus": "lambda"},
              "units": "normalised (centre and scale of the reference implementation)"})
    return scene, ch, faces


def run_reference_shot(shot: ShotConfig, progress_factory=None, run: ShotRun | None = None) -> dict:
    """Simulate a reference-scene shot and write its cache and report (``run``: see
    :class:`pipeline.shotrun.ShotRun`); returns the report."""
    run = run or ShotRun()
    scene, ch, faces = reference_character(shot)
    run.set_last_frame(shot, scene.n_frames - 1)
    progress = progress_factory(ch.prim) if progress_factory else None
    u_c, rep, solver = simulate(ch, progress, run.checkpoint)
    n = ch.mesh.n_vertices
    points = np.empty((len(ch.frames), ch.embedding.shape[0], 3))
    for i in range(len(ch.frames)):
        x = scene.X + ch.rig_displacement(i).reshape(n, 3) + u_c[i]
        points[i] = scene.to_original_units(ch.embedding @ x)
    fps = _fps(scene.dt)
    usd.write_mesh_cache(
        shot.output, f"/{scene.name}/render", points, faces, ch.frames,
        time_codes_per_second=fps, custom_data=run.layer_data(shot), publish_to=run.publish_to)
    return finish_report(shot, ch.frames, [rep], solver_info=ch.settings.as_dict()
                         | {"linear_solver_backend": solver.backend},
                         extra=run.report_data(), pair=run.pair)

