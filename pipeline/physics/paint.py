"""Artists' controls painted on the render mesh, carried onto the sim mesh.

* The **stiffness map** (``primvars:secondary:stiffness``, or the primvar that
  ``stiffness_map`` names): a positive factor per render vertex, carried onto the sim
  vertices with the skinning weights' transfer (:class:`pipeline.simmesh.WeightTransfer`)
  and averaged over each element's vertices; it multiplies the material's stiffness per
  element (per spring on a mass_spring surface). Physics: the constraint still holds.
* The **mask** (``primvars:secondary:mask``, or ``mask_map``): a weight in [0, 1] per
  render vertex, blending the solved secondary motion into the output
  (``primary + mask * embedding @ u_c``; 0 is the rig exactly). A blend after the solve:
  the written points no longer keep ``J^T M u_c = 0`` where the mask is between 0 and 1.
* **Regions** (``regions``): the sim elements whose vertices given joints dominate, or
  whose render vertices carry an id in a primvar, get a material of their own
  (:mod:`pipeline.physics.material` turns them into per-element moduli).

Membership of an element: the indicator of the region (the sum of the region's joint
weights, or ``id == value``) carried onto the sim vertices and averaged over the
element's vertices is more than :data:`MAJORITY`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config.shot import MASK_PRIMVAR, STIFFNESS_PRIMVAR
from ..errors import InputError

__all__ = ["PaintMaps", "read_paint_maps", "carry_to_sim", "element_average", "MAJORITY"]

#: an element belongs to a region when more than this share of it does
MAJORITY = 0.5


@dataclass
class PaintMaps:
    """What the paint maps and regions of one character give.

    Attributes
    ----------
    element_stiffness : (t,) float or None
        Stiffness factor per sim tet (per edge of a surface); None: no map.
    vertex_stiffness : (n,) float or None
        The factor on the sim vertices (a surface's springs average their two ends).
    mask : (r,) float or None
        Blend of the secondary motion per render vertex; None: no mask (all 1).
    element_region : (t,) int or None
        Index into the config's ``regions`` per element, -1 outside every region;
        None: no regions.
    info : dict
        The report's ``paint`` block.
    warnings : list of str
        For the report (a region that holds no element).
    """

    element_stiffness: np.ndarray | None = None
    vertex_stiffness: np.ndarray | None = None
    mask: np.ndarray | None = None
    element_region: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)


def carry_to_sim(values: np.ndarray, transfer) -> np.ndarray:
    """Nonnegative per-render-vertex ``values`` (r,) onto the sim vertices (n,) by the
    character's :class:`~pipeline.simmesh.WeightTransfer` (the skinning weights' own:
    inverse-distance average on the shell, harmonic inside); ``transfer`` None (a
    surface sim mesh: the render surface itself) gives the values as they are."""
    v = np.asarray(values, dtype=float)
    if transfer is None:
        return v.copy()
    top = float(v.max()) if v.size else 0.0
    if top <= 0.0:
        return np.zeros(len(transfer.X))
    w = v / top  # a partition of unity [w, 1 - w]: the transfer normalises its rows
    return transfer.carry(np.stack([w, 1.0 - w], axis=1))[:, 0] * top


def element_average(vertex_values: np.ndarray, mesh) -> np.ndarray:
    """Per element: the mean of its vertices' values (tets; the edges of a surface)."""
    v = np.asarray(vertex_values, dtype=float)
    if mesh.element_kind == "tet":
        return v[mesh.T].mean(axis=1)
    return v[mesh.edges].mean(axis=1)


def _joint_columns(names, joint_names, prim: str, where, key: str) -> list:
    """Columns of the named joints: a full joint path, or a leaf name that is unique."""
    cols = []
    leaves = [j.rsplit("/", 1)[-1] for j in joint_names]
    for name in names:
        if name in joint_names:
            cols.append(joint_names.index(name))
            continue
        hits = [i for i, leaf in enumerate(leaves) if leaf == name]
        if len(hits) == 1:
            cols.append(hits[0])
        elif hits:
            raise InputError(f"joint {name!r} is ambiguous: "
                             f"{', '.join(joint_names[i] for i in hits)}; give its full path",
                             where, f"{prim}: {key}")
        else:
            near = ", ".join(sorted(leaves)[:12])
            raise InputError(f"no joint {name!r} in the skeleton of {prim} (its joints: "
                             f"{near}{', ...' if len(leaves) > 12 else ''})", where,
                             f"{prim}: {key}")
    return cols


def read_paint_maps(cfg, read_primvars, *, prim: str, transfer, mesh,
                    sim_weights=None, joint_names=(), config_path=None,
                    stage_path=None) -> PaintMaps:
    """Read and carry a character's paint maps and regions.

    Parameters
    ----------
    cfg : CharacterConfig
    read_primvars : callable
        ``read_primvars(names, ids) -> {name: (r,) float or None}`` on the render mesh
        (the stage reader, :func:`pipeline.usd.read_point_primvars`, bound to the prim;
        the names in ``ids`` are region ids, read per point by majority, not averaged).
    prim : str
    transfer : WeightTransfer or None
        The character's transfer from its render vertices onto the sim vertices (None
        for a surface sim mesh, which is the render surface).
    mesh : TetMesh or SurfaceMesh
        The sim mesh.
    sim_weights : (n, m) float, optional
        Skinning weights on the sim vertices (regions by joints need them).
    joint_names : tuple of str
        The skeleton's joints, in the weights' column order.
    config_path, stage_path : path, optional
        Named in errors (the config's keys; the stage's primvars).
    """
    named = {"stiffness_map": cfg.stiffness_map, "mask_map": cfg.mask_map}
    defaults = {"stiffness_map": STIFFNESS_PRIMVAR, "mask_map": MASK_PRIMVAR}
    wanted = list(dict.fromkeys([n for n in named.values() if n]
                                + [r.primvar for r in cfg.regions if r.primvar]))
    ids = {r.primvar for r in cfg.regions if r.primvar}
    values = read_primvars(wanted, ids) if wanted else {}
    for key, name in named.items():  # a map the config names must be there
        if name and values.get(name) is None and name != defaults[key]:
            raise InputError(f"the mesh has no primvar 'primvars:{name}' that {key} names: "
                             "paint it, or remove the key to read the default "
                             f"'primvars:{defaults[key]}'", stage_path, f"{prim}: {key}")
    out = PaintMaps()
    stiff = values.get(cfg.stiffness_map) if cfg.stiffness_map else None
    if stiff is not None:
        if not np.all(stiff > 0):
            raise InputError(f"the stiffness map primvars:{cfg.stiffness_map} has values "
                             f"down to {float(stiff.min()):g}: it multiplies the stiffness, "
                             "so it must be positive (0.2 is soft, 100 is nearly rigid)",
                             stage_path, f"{prim}: primvars:{cfg.stiffness_map}")
        out.vertex_stiffness = carry_to_sim(stiff, transfer)
        out.element_stiffness = element_average(out.vertex_stiffness, mesh)
        out.info["stiffness_map"] = {
            "primvar": f"primvars:{cfg.stiffness_map}",
            "range": [float(stiff.min()), float(stiff.max())],
            "element_range": [float(out.element_stiffness.min()),
                              float(out.element_stiffness.max())]}
    mask = values.get(cfg.mask_map) if cfg.mask_map else None
    if mask is not None:
        if np.any(mask < 0) or np.any(mask > 1):
            raise InputError(f"the mask primvars:{cfg.mask_map} has values in "
                             f"[{float(mask.min()):g}, {float(mask.max()):g}]: a mask is a "
                             "blend in [0, 1] (0: the rig exactly, 1: all the secondary "
                             "motion)", stage_path, f"{prim}: primvars:{cfg.mask_map}")
        out.mask = mask
        out.info["mask_map"] = {"primvar": f"primvars:{cfg.mask_map}",
                                "masked_points": int(np.sum(mask < 1)),
                                "zero_points": int(np.sum(mask == 0))}
    if cfg.regions:
        out.element_region, out.info["regions"] = _regions(
            cfg, values, prim, transfer, mesh, sim_weights, joint_names,
            config_path, stage_path)
        for i, what in enumerate(out.info["regions"]):
            if what.get("render_points") == 0:
                ids = np.unique(np.rint(values[cfg.regions[i].primvar]))
                out.warnings.append(
                    f"regions[{i}]: no render point carries id {what['value']} in "
                    f"{what['primvar']} (its ids: "
                    f"{', '.join(f'{v:g}' for v in ids[:12])}{' ...' if len(ids) > 12 else ''})"
                    ": the region is empty")
            elif not what["elements"]:
                out.warnings.append(
                    f"regions[{i}] holds no sim element (a region needs more than half of "
                    "an element's vertices): it has no effect; check its joints or ids, or "
                    "use a finer sim mesh")
    return out


def _regions(cfg, values, prim, transfer, mesh, sim_weights, joint_names,
             config_path, stage_path):
    n_el = mesh.n_tets if mesh.element_kind == "tet" else len(mesh.edges)
    label = np.full(n_el, -1, dtype=np.int64)
    info = []
    for i, region in enumerate(cfg.regions):
        key = f"regions[{i}]"
        if region.joints is not None:
            if sim_weights is None or not joint_names:
                raise InputError("a region by joints needs the skeleton's weights: this "
                                 "character's rig is not 'skel' (a point cache, or rig: "
                                 "handles); use a region by primvar, or rig: skel",
                                 config_path or stage_path, f"{prim}: {key}.joints")
            cols = sorted(set(_joint_columns(region.joints, list(joint_names), prim,
                                             config_path or stage_path, f"{key}.joints")))
            share = np.asarray(sim_weights)[:, cols].sum(axis=1)
            what = {"joints": list(region.joints)}
        else:
            ids = values.get(region.primvar)
            if ids is None:
                raise InputError(f"the mesh has no primvar 'primvars:{region.primvar}' that "
                                 f"{key} names: paint the region ids, or fix the name",
                                 stage_path, f"{prim}: {key}.primvar")
            ids = np.asarray(ids, dtype=float)
            off = np.abs(ids - np.rint(ids)) > 1e-6
            if off.any():
                raise InputError(f"primvars:{region.primvar} holds region ids, which are "
                                 f"whole numbers, but {int(off.sum())} point(s) have "
                                 f"values such as {ids[off][0]:g} (rounding would put them "
                                 "in a region nobody painted): paint whole ids",
                                 stage_path, f"{prim}: {key}.primvar")
            inside = (np.rint(ids) == region.value).astype(float)
            share = carry_to_sim(inside, transfer)
            what = {"primvar": f"primvars:{region.primvar}", "value": region.value,
                    "render_points": int(inside.sum())}
        members = element_average(share, mesh) > MAJORITY
        label[members] = i
        info.append(what | {"elements": int(members.sum())})
    for i, what in enumerate(info):  # after overlaps are settled: what each keeps
        what["elements"] = int(np.sum(label == i))
    return label, info
