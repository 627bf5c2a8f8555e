"""``secondary check``: validate a shot config and its inputs without simulating.

Everything up to the solve is done for real (the config, the input file and every file
it opens, the output path, every prim, the sim meshes, the embedding, the rig, the
material's range for the body, the solver with its constraint), so a check that passes
means ``secondary run`` will start simulating and can write its output. It writes
nothing: no output folder, no subspace cache (a subspace already cached is read; one
that is not is built in memory and dropped), no lock.
"""

from __future__ import annotations

import textwrap

from ..config.shot import load_shot
from ..errors import InputError

__all__ = ["check_shot", "check_config", "warning_lines"]

#: longest line of a warning's details
WIDTH = 100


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
        lines += [x for w in ch.warnings for x in warning_lines("", w)]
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
        lines += [x for s in sims for w in s.warnings for x in warning_lines(f"{s.prim}: ", w)]
    from ..output.provenance import provenance_of
    from .simulate import make_solver, setup_warnings

    provenance_of(shot)  # every file the shot reads can be read (run hashes them first)
    for s in sims:
        # the mass, the constraint and the linear solver (and a subspace's precompute:
        # read from its cache when there, never written: a check writes nothing)
        solver, sub = make_solver(s, save_cache=False)
        lines += [x for w in setup_warnings(s, solver) for x in warning_lines(f"{s.prim}: ", w)]
        if s.contact is not None:
            lines += [x for w in s.contact.rig_warnings(s.frames)
                      for x in warning_lines(f"{s.prim}: ", w)]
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
            f"dt {s.settings.time_step:.4g} s x {s.settings.frame_substeps} substep(s)")
        lines += [f"{s.prim}: {line}" for line in _controls(s.info)]
    prefixes = ("warning: ",) + tuple(f"{s.prim}: warning: " for s in sims)
    warned = sum(1 for line in lines if line.startswith(prefixes))
    lines[0] = (f"config {shot.path}: ok, nothing to act on" if not warned else
                f"config {shot.path}: ok, the run will start; review the {warned} "
                f"warning(s) below")
    return lines


def warning_lines(prefix: str, text: str) -> list[str]:
    """A warning as check prints it: ``PREFIXwarning: WHAT`` on one line, then its
    details (the clauses after the first ``:``, one per ``;``) indented and wrapped
    on the next lines. Parentheses are never split."""
    parts, depth, start, head = [], 0, 0, None
    i = 0
    while i < len(text):
        if text[i] in "([":
            depth += 1
        elif text[i] in ")]" and depth:
            depth -= 1
        if depth == 0 and text.startswith(": " if head is None else "; ", i):
            if head is None:
                head = text[start:i]
            else:
                parts.append(text[start:i])
            start = i = i + 2
            continue
        i += 1
    rest = text[start:]
    if head is None:
        head, rest = rest, ""
    parts += [rest] if rest else []
    out = [f"{prefix}warning: {head}"]
    for part in parts:
        out += textwrap.wrap(part, WIDTH, initial_indent="    ", subsequent_indent="      ")
    return out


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
