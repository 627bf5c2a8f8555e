"""``secondary check``: validate a shot config and its inputs without simulating.

Everything up to the solve is done for real (the config, the input file and every file
it opens, the output path, every prim, the sim meshes, the embedding, the rig, the
material's range for the body, the solver with its constraint), so a check that passes
means ``secondary run`` will start simulating and can write its output.
"""

from __future__ import annotations

from ..config.shot import load_shot
from ..errors import InputError

__all__ = ["check_shot", "check_config"]


def check_shot(path) -> list[str]:
    """Lines describing what the shot will simulate; raises InputError on bad input."""
    return check_config(load_shot(path))


def check_config(shot) -> list[str]:
    """:func:`check_shot` of a shot config already loaded (a batch's merged shot)."""
    if not shot.input.exists():
        raise InputError("input not found", shot.path, "input")
    lines = [f"config {shot.path}: ok", f"input  {shot.input}", f"output {shot.output}"]
    if shot.is_reference_scene:
        from .reference_shot import reference_character

        scene, ch, _ = reference_character(shot)
        enabled = (shot.characters[0] if shot.characters else shot.defaults).enabled
        sims = [ch] if enabled else []
        lines.append(f"reference scene {scene.name}: {scene.n_frames} frames, "
                     f"{scene.n_handles} {scene.kind}")
        lines += [f"warning: {w}" for w in ch.warnings]
        if not enabled:
            lines.append(f"{ch.prim}: secondary motion off (enabled: false)")
    else:
        from .usd_shot import usd_characters

        info, chars, notes = usd_characters(shot)
        sims = [s for _, _, s, _ in chars if s is not None]
        lines.append(f"stage: {info.time_codes_per_second:g} time codes/s, "
                     f"{info.meters_per_unit:g} m/unit, up {info.up_axis}")
        lines += [f"note: {n}" for n in notes]
        lines += [f"{c.prim}: secondary motion off (enabled: false)"
                  for c, _, s, _ in chars if s is None]
        lines += [f"{s.prim}: warning: {w}" for s in sims for w in s.warnings]
    from ..output.provenance import provenance_of
    from .simulate import make_solver, setup_warnings

    provenance_of(shot)  # every file the shot reads can be read (run hashes them first)
    for s in sims:
        # the mass, the constraint and the linear solver (and a subspace's precompute,
        # which is cached for the run)
        solver, sub = make_solver(s)
        lines += [f"{s.prim}: warning: {w}" for w in setup_warnings(s, solver)]
        if s.contact is not None:
            lines += [f"{s.prim}: warning: {w}" for w in s.contact.rig_warnings(s.frames)]
        if sub is not None:
            lines.append(f"{s.prim}: subspace {sub['type']}, {sub.get('modes')} modes, "
                         f"{sub.get('clusters')} clusters ({sub['cache']}, "
                         f"{sub['precompute_s']:.2f} s)")
        lines.append(
            f"{s.prim}: {len(s.frames)} frames [{s.frames[0]:g}, {s.frames[-1]:g}], sim mesh "
            f"{s.mesh.n_vertices} vertices / "
            + (f"{s.mesh.n_tets} tets, " if s.mesh.element_kind == "tet" else
               f"{s.mesh.n_faces} triangles (mass-spring), ") +
            f"{s.embedding.shape[0]} render points, rig parameters {s.J.shape[1]}, "
            f"dt {s.settings.time_step:.4g} s x {s.settings.substeps} substep(s)")
        lines += [f"{s.prim}: {line}" for line in _controls(s.info)]
    return lines


def _range(v, unit: str) -> str:
    if isinstance(v, dict):
        return f"{v['min']:.3g} to {v['max']:.3g} {unit}"
    return f"{v:.3g} {unit}"


def _controls(info: dict) -> list[str]:
    """What the dials, paint maps and regions made of a character (its report's
    ``material_effective`` and ``paint``), one line each."""
    out = []
    eff = info.get("material_effective") or {}
    if eff:
        parts = []
        if "first_mode_hz" in eff:
            parts.append(f"first mode {eff['first_mode_hz']:.3g} Hz")
        if "youngs_modulus" in eff:
            parts.append(f"youngs_modulus {_range(eff['youngs_modulus'], 'Pa')}")
        if "stiffness_damping" in eff:
            parts.append(f"damping ratio {eff['damping_ratio']:g} (stiffness damping "
                         f"{eff['stiffness_damping']:.3g} s)")
        out.append("material: " + ", ".join(parts))
    paint = info.get("paint") or {}
    if "stiffness_map" in paint:
        m = paint["stiffness_map"]
        out.append(f"stiffness map {m['primvar']}: {m['range'][0]:g} to {m['range'][1]:g}")
    if "mask_map" in paint:
        m = paint["mask_map"]
        out.append(f"mask {m['primvar']}: {m['masked_points']} points below 1, "
                   f"{m['zero_points']} at 0")
    for i, r in enumerate(paint.get("regions", ())):
        what = (f"joints {', '.join(r['joints'])}" if "joints" in r else
                f"{r['primvar']} = {r['value']}")
        out.append(f"regions[{i}] ({what}): {r['elements']} sim elements")
    return out
