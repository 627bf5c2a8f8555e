"""Shots whose input is an animated USD cache: UsdSkel characters and point caches.

Per character: the render surface at rest (world space, converted to metres) gives the
sim mesh (voxel lattice, a tet-mesh file or a TetMesh prim) and the embedding of the
render vertices in it. The rig on the sim mesh:

- ``skel``: the joints' skinning transforms from UsdSkel applied by linear blend
  skinning to the sim vertices, with the joint weights carried onto them; J is the LBS
  matrix (constant over the shot). The render surface's primary motion stays UsdSkel's
  own skinning (blend shapes and dual-quaternion skinning included).
- ``handles``: a point cache's primary motion is the cache itself, carried onto the sim
  vertices exactly for affine motions (:class:`simmesh.DisplacementTransfer`); J is the LBS matrix of the config's handles with harmonic weights
  computed on the sim mesh (no per-frame rig fitting: the constraint only uses J).

The render points written are ``primary + embedding @ u_c``, back in stage units and
in each mesh's local space, as an ``over`` layer. :func:`simulate_usd_stage` does it all
on an open stage and returns the layer (no sublayer) and the report, writing nothing: the
in-process API (:mod:`pipeline.api`) returns that layer; :func:`run_usd_shot`
(``secondary run``) opens the input file, calls it, and writes the layer over the input
and the report.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from rigs import harmonic_weights, lbs_jacobian, nearest_vertices
from secondary.surface import SurfaceMesh
from secondary.tetmesh import TetMesh

from .. import usd
from ..config.shot import DEFAULT_MATERIAL, CharacterConfig, ShotConfig, SimMeshConfig
from ..errors import InputError
from ..output.report import CharacterReport, assemble_report, write_report
from .context import ShotRun
from ..physics.contact import check_contact_config, contact_setup
from ..physics.embedding_cache import cached_embedding
from ..physics.subspace import cache_dir
from ..physics.material import character_material
from ..physics.paint import read_paint_maps
from .simulate import SimCharacter, simulate, solver_settings
from ..physics.stiffness import effective_range_error, material_range_error
from ..simmesh import (DisplacementTransfer, WeightTransfer, tet_mesh_from_file,
                      tetrahedralize, voxel_tet_mesh)

__all__ = ["run_usd_shot", "simulate_usd_stage", "usd_characters"]

log = logging.getLogger(__name__)


def _sim_mesh(cfg: CharacterConfig, shot: ShotConfig, ch, to_m: float, model: str, stage):
    sm = cfg.sim_mesh
    key = f"{ch.prim}: sim_mesh"
    if model == "mass_spring" or sm.type == "surface":
        if model != "mass_spring" or sm.type not in ("surface", SimMeshConfig.type):
            raise InputError("a 'surface' sim mesh goes with the 'mass_spring' material and "
                             "mass_spring with a surface sim mesh", shot.path, key)
        try:
            return SurfaceMesh(ch.rest_points * to_m, ch.faces)
        except ValueError as err:
            raise InputError(str(err), shot.path, key) from None
    if sm.type == "voxel":
        try:
            X, T = voxel_tet_mesh(ch.rest_points * to_m, ch.faces, sm.resolution)
        except InputError as err:  # too large for its resolution: the config's key
            if err.key is None:
                raise
            raise InputError(err.message, shot.path, f"{ch.prim}: {err.key}") from None
    elif sm.type == "file":
        X, T = tet_mesh_from_file(sm.path)
        X = X * to_m
    elif sm.type == "prim":
        X, T = usd.read_tet_mesh_prim(stage, sm.prim)
        X = X * to_m
    else:
        try:
            X, T = tetrahedralize(ch.rest_points * to_m, ch.faces)
        except ImportError:
            raise InputError("sim_mesh type 'tetrahedralize' needs the optional package "
                             "wildmeshing (pip install 'secondary[tetra]'); or use type "
                             "'voxel' or a tet mesh file", shot.path, key) from None
    try:
        return TetMesh(X, T)
    except ValueError as err:
        raise InputError(str(err), shot.path, key) from None


def _handle_weights(cfg: CharacterConfig, shot: ShotConfig, X: np.ndarray, T, to_m: float):
    if not cfg.handles:
        raise InputError("a point cache needs 'handles' (positions with radii, or vertex "
                         "lists) to define its rig", shot.path, f"{cfg.prim}: handles")
    regions = []
    for i, h in enumerate(cfg.handles):
        if h.vertices is not None:
            v = np.asarray(h.vertices)
            if v.max() >= len(X):
                raise InputError(f"vertex {v.max()} out of range: the sim mesh has {len(X)} "
                                 "vertices", shot.path, f"{cfg.prim}: handles[{i}]")
            regions.append(v)
        else:
            r = None if h.radius is None else h.radius * to_m
            regions.append(nearest_vertices(X, np.asarray(h.position)[None] * to_m,
                                            r if r is not None else 0.0)[0])
    try:
        if isinstance(T, sp.spmatrix):  # a surface: its Laplacian
            return harmonic_weights(X, None, regions, laplacian=T)
        return harmonic_weights(X, T, regions)
    except ValueError as err:
        raise InputError(str(err), shot.path, f"{cfg.prim}: handles") from None


def usd_characters(shot: ShotConfig, stage=None):
    """Read the shot's characters and build their :class:`SimCharacter`.

    ``stage``: the open input stage (read, never modified); None opens ``shot.input``.
    The output path, when the shot has one, is checked before anything is built.

    Returns (info, list of (character config, usd Character, SimCharacter or None,
    indices of the simulated frames in the Character's frames), notes).
    """
    stage = usd.open_stage(shot.input) if stage is None else stage
    info = usd.stage_info(stage)
    _check_stage(info)
    if shot.output is not None:
        usd.check_output_path(shot.output, shot.input, stage)
    configs = list(shot.characters)
    prims = [c.prim for c in configs] if configs else None
    # every frame of the stage is read and written (once skinning is off for a mesh,
    # frames outside the layer's samples would hold its first or last sample); only
    # the shot's range is simulated, the rest keeps the primary motion
    chars, notes = usd.read_characters(stage, prims=prims)
    if chars and shot.frames is not None:
        all_frames = chars[0].frames
        if shot.frames[0] < all_frames[0] or shot.frames[1] > all_frames[-1]:
            raise InputError(f"frames {list(shot.frames)} reach outside the stage's range "
                             f"[{all_frames[0]:g}, {all_frames[-1]:g}]", *shot.frames_origin())
    if not chars:
        raise InputError("no skinned meshes found: name the meshes to simulate under "
                         "'characters' (a point cache needs a 'prim' and 'handles')", shot.input)
    by_prim = {c.prim: c for c in configs}
    simulated = {ch.prim for ch in chars
                 if (by_prim.get(ch.prim) or _with_prim(shot.defaults, ch.prim)).enabled}
    out = []
    for ch in chars:
        cfg = by_prim.get(ch.prim) or _with_prim(shot.defaults, ch.prim)
        sel = np.arange(len(ch.frames))
        if shot.frames is not None:
            sel = np.flatnonzero((ch.frames >= shot.frames[0]) & (ch.frames <= shot.frames[1]))
            if len(sel) == 0:
                raise InputError(f"no time code of the stage lies in frames {list(shot.frames)}",
                                 *shot.frames_origin())
        if not cfg.enabled:
            out.append((cfg, ch, None, sel))
            continue
        try:
            out.append((cfg, ch, _sim_character(cfg, shot, ch, info, sel, stage, simulated),
                        sel))
        except InputError as err:
            if err.path is None and err.key is None:  # from a helper that knows no file
                raise InputError(err.message, shot.input, ch.prim) from None
            raise
    return info, out, notes


def _check_stage(info) -> None:
    """The stage metadata the time step and the units come from must make sense."""
    for key, v in (("timeCodesPerSecond", info.time_codes_per_second),
                   ("metersPerUnit", info.meters_per_unit)):
        if not (v > 0 and v < float("inf")):
            raise InputError(f"{key} is {v:g}: it must be a positive number (the time step "
                             "is the time codes' spacing over timeCodesPerSecond, lengths are "
                             "converted to metres by metersPerUnit)", info.path, key)


def _check_surface(shot: ShotConfig, ch, rig: str) -> None:
    """A character with no size, or a skeleton that moves none of its points, has no
    secondary motion to simulate."""
    if not ch.extent_diagonal > 0:
        raise InputError(f"all {ch.n_points} points of the mesh coincide at rest (frame "
                         f"{ch.frames[0]:g}): it has no size to simulate; check its points "
                         "or leave it out of 'characters'", shot.input, ch.prim)
    if rig == "skel" and ch.weights is not None and not np.any(ch.weights > 0):
        raise InputError(f"the skinning weights of all {ch.n_points} points are zero "
                         "(primvars:skel:jointWeights): no joint moves the mesh; fix the "
                         "weights, or give a point-cache rig (rig: handles)", shot.input,
                         ch.prim)


def _sim_character(cfg: CharacterConfig, shot: ShotConfig, ch, info, sel,
                   stage, simulated=frozenset()) -> SimCharacter:
    """The :class:`SimCharacter` of one enabled character of a USD shot: its checks, its
    sim mesh and embedding, its rig, its solver settings and its material, in turn."""
    rig = cfg.rig or ("skel" if ch.kind == "skel" else "handles")
    _check_character(cfg, shot, ch, rig)
    to_m = info.meters_per_unit
    material_cfg = cfg.material.over(DEFAULT_MATERIAL)
    dt = _frame_time_step(shot, ch, sel, info)
    size = ch.extent_diagonal * to_m
    bad = material_range_error(vars(material_cfg), size, dt)
    if bad is not None:
        raise InputError(bad[1], shot.path, f"{ch.prim}: {bad[0]}")
    mesh = _sim_mesh(cfg, shot, ch, to_m, material_cfg.model, stage)
    rest_m = ch.rest_points * to_m
    surface = mesh.element_kind != "tet"
    cache = None if cfg.subspace is None else cache_dir(cfg.subspace, shot.output)
    emb, save_embedding = (None, None) if surface else \
        cached_embedding(mesh.X, mesh.T, rest_m, cache)
    E = sp.identity(len(rest_m), format="csr") if surface else emb.matrix
    # one transfer of values from the render points onto the sim vertices, for the
    # skinning weights and every paint map (None: the surface is the sim mesh itself)
    weight_transfer = None if surface else WeightTransfer(rest_m, mesh.X, T=mesh.T,
                                                          embedding=emb)
    rig_p = None  # a point cache has no rig parameters
    if rig == "skel":
        W, J, rig_u, rig_p = _skel_rig(ch, mesh, weight_transfer, to_m, sel)
    else:
        W, J, rig_u = _handle_rig(cfg, shot, ch, mesh, E, rest_m, to_m, sel)
    leaking, rest_shape, warnings = _leaking_and_rest_shape(cfg, mesh)
    up = (0.0, 0.0, 1.0) if info.up_axis == "Z" else (0.0, 1.0, 0.0)
    settings = solver_settings(cfg, shot, dt, material_cfg, leaking, rest_shape, up=up)
    paint = read_paint_maps(
        cfg, lambda names, ids: usd.read_point_primvars(stage, ch.prim, names,
                                                        float(ch.frames[0]), ids=ids),
        prim=ch.prim, transfer=weight_transfer, mesh=mesh,
        sim_weights=W if rig == "skel" else None,
        joint_names=tuple(ch.joint_names) if rig == "skel" else (), config_path=shot.path,
        stage_path=shot.input)
    resolved = character_material(material_cfg, cfg.regions, paint, mesh=mesh, J=J,
                                  settings=settings, time_step=dt, prim=ch.prim,
                                  config_path=shot.path)
    bad = effective_range_error(vars(material_cfg), resolved.effective, size, dt)
    if bad is not None:
        raise InputError(bad[1], shot.path, f"{ch.prim}: {bad[0]}")
    if resolved.stiffness_damping is not None:
        settings = replace(settings, stiffness_damping=resolved.stiffness_damping,
                           mass_damping=resolved.mass_damping)
    warnings += paint.warnings + resolved.warnings
    if paint.mask is not None:  # the painted blend of the output: what is written and
        E = sp.diags(paint.mask) @ E  # reported is mask * (E @ u_c) (docs/config.md)
    info_extra = {"paint": paint.info} if paint.info else {}
    contact = None
    if cfg.contact is not None:
        contact = _contact(cfg, shot, ch, info, sel, stage, simulated, E, size)
        info_extra["contact"] = contact.info
    if resolved.effective:
        info_extra["material_effective"] = resolved.effective
    return SimCharacter(
        prim=ch.prim, mesh=mesh, material=resolved.material, J=J, rig_displacement=rig_u,
        rig_parameters=rig_p, pending_saves=[save_embedding] if save_embedding else [],
        frames=ch.frames[sel], embedding=E, render_size=size, settings=settings,
        warnings=warnings, subspace=cfg.subspace,
        subspace_cache=None if cfg.subspace is None else cache_dir(cfg.subspace, shot.output),
        info={"rig": rig, "sim_mesh": {"type": "surface" if surface else cfg.sim_mesh.type,
                                        "vertices": mesh.n_vertices,
                                        "elements": mesh.n_faces if surface else mesh.n_tets},
              "material": material_cfg.report | resolved.mean_modulus,
              "render_points": int(ch.n_points)} | info_extra,
        contact=contact,
        handle_names=tuple(ch.joint_names) if rig == "skel" else
        tuple(f"handles[{i}]" for i in range(len(cfg.handles))),
        finer_mesh=_finer_mesh_hint(cfg) if not surface else None, config_path=shot.path)


def _contact(cfg: CharacterConfig, shot: ShotConfig, ch, info, sel, stage, simulated, E,
             size: float):
    """The character's :class:`pipeline.physics.contact.ContactSetup`."""
    check_contact_config(cfg, ch.prim, shot.path, simulated)
    colliders = None
    if cfg.contact.colliders:
        colliders = usd.read_colliders(stage, cfg.contact.colliders, ch.frames[sel],
                                       shot.input, shot.path,
                                       key=f"{ch.prim}: contact.colliders")
    up = (0.0, 0.0, 1.0) if info.up_axis == "Z" else (0.0, 1.0, 0.0)
    return contact_setup(cfg.contact, ch.primary_points[sel], ch.rest_points, ch.faces, E,
                         info.meters_per_unit, up, size, colliders)


def _check_character(cfg: CharacterConfig, shot: ShotConfig, ch, rig: str) -> None:
    """Refuse a character the shot cannot simulate, naming why."""
    if ch.skinning_off and not cfg.handles:
        raise InputError("its skinning is switched off (an empty skel:skeleton over its "
                         "weights): the stage already shows secondary's result for it; "
                         "simulate the stage without that layer (take an applied augment "
                         "layer off, or run on the input instead of the output)",
                         shot.input, ch.prim)
    _check_surface(shot, ch, rig)
    if rig == "skel" and ch.kind != "skel":
        raise InputError("rig 'skel' needs a mesh bound to a UsdSkel skeleton",
                         shot.path, f"{ch.prim}: rig")


def _frame_time_step(shot: ShotConfig, ch, sel, info) -> float:
    """Seconds between the character's frames (evenly spaced time codes)."""
    steps = np.diff(ch.frames[sel])
    if len(steps) and not np.allclose(steps, steps[0]):
        raise InputError("frames must be evenly spaced time codes", shot.input, ch.prim)
    return (steps[0] if len(steps) else 1.0) / info.time_codes_per_second


def _skel_rig(ch, mesh, weight_transfer, to_m: float, sel):
    """A UsdSkel character's rig on the sim mesh: the joint weights carried onto it
    (``W``, (n, m)), the LBS Jacobian ``J``, ``u_r(i) = J p_i - X`` and ``p(i) = p_i``,
    the frame's skinning transforms (metres)."""
    W = ch.weights if weight_transfer is None else weight_transfer.carry(ch.weights)
    S = np.array(ch.skinning_transforms, dtype=float)  # (F, m, 4, 4) row-vector
    S[..., 3, :3] *= to_m
    # row-vector [x, 1] @ S  ==  column-vector A @ [x; 1] with A = S[:, :3].T
    A = np.transpose(S[..., :, :3], (0, 1, 3, 2))[sel]  # (F, m, 3, 4)
    J = lbs_jacobian(mesh.X, W)
    X0 = mesh.X.ravel()
    return W, J, (lambda i: J @ A[i].reshape(-1) - X0), (lambda i: A[i].reshape(-1))


def _handle_rig(cfg: CharacterConfig, shot: ShotConfig, ch, mesh, E, rest_m, to_m: float,
                sel):
    """A point cache's rig on the sim mesh: the config's handles' weights ``W``, their
    LBS Jacobian ``J``, and ``u_r(i)`` the cache's own displacement carried onto the sim
    vertices (the surface's own on a surface sim mesh)."""
    surface = mesh.element_kind != "tet"
    W = _handle_weights(cfg, shot, mesh.X, mesh.laplacian if surface else mesh.T, to_m)
    J = lbs_jacobian(mesh.X, W)
    U = ch.primary_points[sel] * to_m - rest_m[None]
    if surface:
        return W, J, (lambda i: U[i].ravel())
    displacement_transfer = DisplacementTransfer(mesh.X, mesh.T, E, rest_m)
    return W, J, (lambda i: displacement_transfer(U[i]).ravel())


def _leaking_and_rest_shape(cfg: CharacterConfig, mesh):
    """Momentum leaking, the rest shape strain is measured from, and the warning when
    leaking had to be switched off.

    A tet-mesh character: strain from the rig's shape (the physics never undoes the rig's
    deformation; a stiff material follows the rig exactly) and momentum leaking (which,
    with it, is where a linear rig's inertia shows); a surface: strain from rest, and no
    interior to leak from."""
    surface = mesh.element_kind != "tet"
    default_leak, default_rest = (False, "rest") if surface else (True, "rig")
    leaking = default_leak if cfg.momentum_leaking is None else cfg.momentum_leaking
    warnings = []
    if leaking and cfg.momentum_leaking is None and \
            len(mesh.surface_vertices) == mesh.n_vertices:
        leaking = False
        warnings.append(f"momentum leaking is off: the sim mesh ({mesh.n_vertices} "
                        "vertices) has no interior vertex; a finer sim_mesh resolution "
                        "turns it on")
    return leaking, cfg.rest_shape or default_rest, warnings


def _finer_mesh_hint(cfg: CharacterConfig) -> str | None:
    """What to change when the sim mesh is too coarse for the rig."""
    if cfg.sim_mesh.type != "voxel":
        return (f"a finer sim mesh (type {cfg.sim_mesh.type}) gives each of them more "
                "vertices")
    r = cfg.sim_mesh.resolution
    return (f"the sim mesh is too coarse for the rig: a finer sim_mesh.resolution (now {r}; "
            f"try {2 * r}) gives each of them more vertices")


def _with_prim(defaults: CharacterConfig, prim: str) -> CharacterConfig:
    return replace(defaults, prim=prim)


def simulate_usd_stage(shot: ShotConfig, stage, progress_factory=None,
                       run: ShotRun | None = None):
    """Simulate a USD shot on an open stage: the core that ``secondary run`` (through
    :func:`run_usd_shot`) and the in-process API (:mod:`pipeline.api`) share.

    ``stage`` is read, never modified. A shot without ``input`` (the API's) is named by
    the stage's root layer in messages, the layer's customLayerData and the report.
    ``progress_factory(label)`` may return a callable ``(done, total)``; ``run``: see
    :class:`pipeline.shot.context.ShotRun`. Writes nothing but the checkpoint of ``run`` and
    the subspace cache where the config or ``$SECONDARY_CACHE`` asks for one.

    Returns
    -------
    layer : Sdf.Layer
        Anonymous, ``over`` specs only, no sublayer (:func:`pipeline.usd.augmented_layer`).
    report : dict
        The report as data (:func:`pipeline.output.report.assemble_report`), not written.
    """
    run = run or ShotRun()
    if shot.input is None:
        shot = replace(shot, input=Path(usd.stage_name(stage)))
    info, chars, notes = usd_characters(shot, stage)
    to_m = info.meters_per_unit
    overrides, reports, solver_info = {}, [], {}
    for cfg, ch, sim, sel in chars:
        primary = ch.primary_points
        if sim is None:
            rep = CharacterReport(ch.prim, enabled=False)
            for t in ch.frames[sel]:
                rep.add_idle(t)
            world = primary
        else:
            progress = progress_factory(ch.prim) if progress_factory else None
            done = simulate(sim, progress, run.checkpoint)
            rep, solver = done.report, done.solver
            world = np.array(primary, dtype=float)
            world[sel] += done.render_displacements(sim.embedding) / to_m
            solver_info[ch.prim] = sim.settings.as_dict() | {"linear_solver_backend": solver.backend}
        overrides[ch.prim] = usd.world_to_local(world, ch.mesh_to_world)
        reports.append(rep)
    frames = chars[0][1].frames
    report_frames = frames[chars[0][3]]
    written = _written_frames(shot, frames, chars[0][3])
    run.set_last_frame(shot, frames[-1])
    layer = usd.augmented_layer(
        stage, {p: pts[written] for p, pts in overrides.items()}, frames[written],
        time_codes_per_second=info.time_codes_per_second, custom_data=run.layer_data(shot),
        where=shot.output, tag=".usda" if shot.output is None else shot.output.suffix.lower(),
        time_range=(frames[written][0], frames[written][-1])
        if len(written) < len(frames) else None)
    layer_info = {"outside_range": shot.outside_range,
                  "layer_frames": [float(frames[written][0]), float(frames[written][-1])],
                  "layer_samples": int(len(written))}
    report = assemble_report(shot, report_frames, reports, solver_info=solver_info,
                             extra={"notes": notes, "meters_per_unit": to_m,
                                    "up_axis": info.up_axis} | layer_info | run.report_data())
    return layer, report


def _written_frames(shot: ShotConfig, frames, simulated) -> np.ndarray:
    """Indices of the stage's frames the layer holds: the simulated ones
    (``outside_range: shot``), or every frame of the stage (``rig``: the frames outside
    the shot keep the rig's motion, so the composed stage still moves there)."""
    if shot.outside_range == "rig":
        return np.arange(len(frames))
    return np.asarray(simulated)


def run_usd_shot(shot: ShotConfig, progress_factory=None, run: ShotRun | None = None) -> dict:
    """Simulate a USD shot and write its layer over the input and its report (``run``:
    see :class:`pipeline.shot.context.ShotRun`); returns the report."""
    run = run or ShotRun()
    stage = run.stage if run.stage is not None else usd.open_stage(shot.input)
    layer, report = simulate_usd_stage(shot, stage, progress_factory, run)
    usd.write_over_input(layer, shot.output, shot.input, flatten=shot.flatten,
                         publish_to=run.publish_to)
    return write_report(shot, report, run.pair)

