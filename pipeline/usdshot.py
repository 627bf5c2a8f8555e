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
in each mesh's local space, as an ``over`` layer that sublayers the input.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp

from rigs import harmonic_weights, lbs_jacobian, nearest_vertices
from secondary.surface import SurfaceMesh
from secondary.tetmesh import TetMesh

from . import usd
from .config import DEFAULT_MATERIAL, CharacterConfig, ShotConfig, SimMeshConfig
from .errors import InputError
from .report import CharacterReport, finish_report
from .shotrun import ShotRun
from .subspace import cache_dir
from .simulate import SimCharacter, make_material, simulate, solver_settings
from .stiffness import material_range_error
from .simmesh import (DisplacementTransfer, embed, tet_mesh_from_file, tetrahedralize, transfer_weights,
                      voxel_tet_mesh)

__all__ = ["run_usd_shot", "usd_characters"]

log = logging.getLogger(__name__)


def _sim_mesh(cfg: CharacterConfig, shot: ShotConfig, ch, to_m: float, model: str):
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
        X, T = usd.read_tet_mesh_prim(shot.input, sm.prim)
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


def usd_characters(shot: ShotConfig):
    """Read the shot's characters and build their :class:`SimCharacter`.

    Returns (info, list of (character config, usd Character, SimCharacter or None,
    indices of the simulated frames in the Character's frames), notes).
    """
    info = usd.stage_info(shot.input)
    _check_stage(info)
    usd.check_output_path(shot.output, shot.input)
    configs = list(shot.characters)
    prims = [c.prim for c in configs] if configs else None
    # every frame of the stage is read and written (once skinning is off for a mesh,
    # frames outside the layer's samples would hold its first or last sample); only
    # the shot's range is simulated, the rest keeps the primary motion
    chars, notes = usd.read_characters(shot.input, prims=prims)
    if chars and shot.frames is not None:
        all_frames = chars[0].frames
        if shot.frames[0] < all_frames[0] or shot.frames[1] > all_frames[-1]:
            raise InputError(f"frames {list(shot.frames)} reach outside the stage's range "
                             f"[{all_frames[0]:g}, {all_frames[-1]:g}]", shot.path, "frames")
    if not chars:
        raise InputError("no skinned meshes found: name the meshes to simulate under "
                         "'characters' (a point cache needs a 'prim' and 'handles')", shot.input)
    by_prim = {c.prim: c for c in configs}
    out = []
    for ch in chars:
        cfg = by_prim.get(ch.prim) or _with_prim(shot.defaults, ch.prim)
        sel = np.arange(len(ch.frames))
        if shot.frames is not None:
            sel = np.flatnonzero((ch.frames >= shot.frames[0]) & (ch.frames <= shot.frames[1]))
            if len(sel) == 0:
                raise InputError(f"no time code of the stage lies in frames {list(shot.frames)}",
                                 shot.path, "frames")
        if not cfg.enabled:
            out.append((cfg, ch, None, sel))
            continue
        try:
            out.append((cfg, ch, _sim_character(cfg, shot, ch, info, sel), sel))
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


def _sim_character(cfg: CharacterConfig, shot: ShotConfig, ch, info, sel) -> SimCharacter:
    """The :class:`SimCharacter` of one enabled character of a USD shot."""
    rig = cfg.rig or ("skel" if ch.kind == "skel" else "handles")
    _check_surface(shot, ch, rig)
    to_m = info.meters_per_unit
    up = (0.0, 0.0, 1.0) if info.up_axis == "Z" else (0.0, 1.0, 0.0)
    material_cfg = cfg.material.over(DEFAULT_MATERIAL)
    material = make_material(material_cfg)
    steps = np.diff(ch.frames[sel])
    if len(steps) and not np.allclose(steps, steps[0]):
        raise InputError("frames must be evenly spaced time codes", shot.input, ch.prim)
    dt = (steps[0] if len(steps) else 1.0) / info.time_codes_per_second
    size = ch.extent_diagonal * to_m
    bad = material_range_error(vars(material_cfg), size, dt)
    if bad is not None:
        raise InputError(bad[1], shot.path, f"{ch.prim}: {bad[0]}")
    mesh = _sim_mesh(cfg, shot, ch, to_m, material_cfg.model)
    rest_m = ch.rest_points * to_m
    surface = isinstance(mesh, SurfaceMesh)
    E = sp.identity(len(rest_m), format="csr") if surface else \
        embed(mesh.X, mesh.T, rest_m).matrix
    if rig == "skel":
        if ch.kind != "skel":
            raise InputError("rig 'skel' needs a mesh bound to a UsdSkel skeleton",
                             shot.path, f"{ch.prim}: rig")
        W = ch.weights if surface else transfer_weights(rest_m, ch.weights, mesh.X, T=mesh.T)
        S = np.array(ch.skinning_transforms, dtype=float)  # (F, m, 4, 4) row-vector
        S[..., 3, :3] *= to_m
        # row-vector [x, 1] @ S  ==  column-vector A @ [x; 1] with A = S[:, :3].T
        A = np.transpose(S[..., :, :3], (0, 1, 3, 2))  # (F, m, 3, 4)
        J = lbs_jacobian(mesh.X, W)
        X0 = mesh.X.ravel()
        A = A[sel]
        rig_u = (lambda J, A, X0: (lambda i: J @ A[i].reshape(-1) - X0))(J, A, X0)
    else:
        W = _handle_weights(cfg, shot, mesh.X, mesh.laplacian if surface else mesh.T, to_m)
        J = lbs_jacobian(mesh.X, W)
        U = ch.primary_points[sel] * to_m - rest_m[None]
        if surface:
            rig_u = (lambda U: (lambda i: U[i].ravel()))(U)
        else:
            transfer = DisplacementTransfer(mesh.X, mesh.T, E, rest_m)
            rig_u = (lambda f, U: (lambda i: f(U[i]).ravel()))(transfer, U)
    # a tet-mesh character: strain from the rig's shape (the physics never undoes the
    # rig's deformation; a stiff material follows the rig exactly) and momentum
    # leaking (which, with it, is where a linear rig's inertia shows); a surface:
    # strain from rest, and no interior to leak from
    default_leak, default_rest = (False, "rest") if surface else (True, "rig")
    leaking = default_leak if cfg.momentum_leaking is None else cfg.momentum_leaking
    warnings = []
    if leaking and cfg.momentum_leaking is None and \
            len(mesh.surface_vertices) == mesh.n_vertices:
        leaking = False
        warnings.append(f"momentum leaking is off: the sim mesh ({mesh.n_vertices} "
                        "vertices) has no interior vertex; a finer sim_mesh resolution "
                        "turns it on")
    rest_shape = cfg.rest_shape or default_rest
    settings = solver_settings(cfg, shot, dt, material_cfg, leaking, rest_shape, up=up)
    return SimCharacter(
        prim=ch.prim, mesh=mesh, material=material, J=J, rig_displacement=rig_u,
        frames=ch.frames[sel], embedding=E, render_size=size, settings=settings,
        warnings=warnings, subspace=cfg.subspace,
        subspace_cache=None if cfg.subspace is None else cache_dir(cfg.subspace, shot.output),
        info={"rig": rig, "sim_mesh": {"type": "surface" if surface else cfg.sim_mesh.type,
                                        "vertices": mesh.n_vertices,
                                        "elements": mesh.n_faces if surface else mesh.n_tets},
              "material": {k: v for k, v in vars(material_cfg).items() if v is not None},
              "render_points": int(ch.n_points)},
        handle_names=tuple(ch.joint_names) if rig == "skel" else
        tuple(f"handles[{i}]" for i in range(len(cfg.handles))),
        finer_mesh=_finer_mesh_hint(cfg) if not surface else None)


def _finer_mesh_hint(cfg: CharacterConfig) -> str | None:
    """What to change when the sim mesh is too coarse for the rig."""
    if cfg.sim_mesh.type != "voxel":
        return (f"a finer sim mesh (type {cfg.sim_mesh.type}) gives each of them more "
                "vertices")
    r = cfg.sim_mesh.resolution
    return (f"the sim mesh is too coarse for the rig: a finer sim_mesh.resolution (now {r}; "
            f"try {2 * r}) gives each of them more vertices")


def _with_prim(defaults: CharacterConfig, prim: str) -> CharacterConfig:
    from dataclasses import replace

    return replace(defaults, prim=prim)


def run_usd_shot(shot: ShotConfig, progress_factory=None, run: ShotRun | None = None) -> dict:
    """Simulate a USD shot and write its layer and report (``run``: see
    :class:`pipeline.shotrun.ShotRun`); returns the report."""
    run = run or ShotRun()
    info, chars, notes = usd_characters(shot)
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
            u_c, rep, solver = simulate(sim, progress, run.checkpoint)
            world = np.array(primary, dtype=float)
            world[sel] += np.stack([sim.embedding @ u for u in u_c]) / to_m
            solver_info[ch.prim] = sim.settings.as_dict() | {"linear_solver_backend": solver.backend}
        overrides[ch.prim] = usd.world_to_local(world, ch.mesh_to_world)
        reports.append(rep)
    frames = chars[0][1].frames
    report_frames = frames[chars[0][3]]
    run.set_last_frame(shot, frames[-1])
    usd.write_augmented_layer(
        shot.output, shot.input, overrides, frames,
        time_codes_per_second=info.time_codes_per_second,
        custom_data=run.layer_data(shot), flatten=shot.flatten, publish_to=run.publish_to)
    return finish_report(shot, report_frames, reports, solver_info=solver_info,
                         extra={"notes": notes, "meters_per_unit": to_m,
                                "up_axis": info.up_axis} | run.report_data(), pair=run.pair)

