"""``secondary check``: validate a shot config and its inputs without simulating.

Everything up to the solve is done for real (the config, the input file, every prim,
the sim meshes, the embedding, the rig and its constraint), so a check that passes means
``secondary run`` will start simulating.
"""

from __future__ import annotations

from .config import load_shot
from .errors import InputError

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
        from .refshot import reference_character

        scene, ch, _ = reference_character(shot)
        sims = [ch]
        lines.append(f"reference scene {scene.name}: {scene.n_frames} frames, "
                     f"{scene.n_handles} {scene.kind}")
    else:
        from .usdshot import usd_characters

        info, chars, notes = usd_characters(shot)
        sims = [s for _, _, s, _ in chars if s is not None]
        lines.append(f"stage: {info.time_codes_per_second:g} time codes/s, "
                     f"{info.meters_per_unit:g} m/unit, up {info.up_axis}")
        lines += [f"note: {n}" for n in notes]
        lines += [f"{c.prim}: secondary motion off (enabled: false)"
                  for c, _, s, _ in chars if s is None]
    for s in sims:
        lines.append(
            f"{s.prim}: {len(s.frames)} frames [{s.frames[0]:g}, {s.frames[-1]:g}], sim mesh "
            f"{s.mesh.n_vertices} vertices / "
            + (f"{s.mesh.n_tets} tets, " if hasattr(s.mesh, "n_tets") else
               f"{s.mesh.n_faces} triangles (mass-spring), ") +
            f"{s.embedding.shape[0]} render points, rig parameters {s.J.shape[1]}, "
            f"dt {s.settings.time_step:.4g} s x {s.settings.substeps} substep(s)")
    return lines
