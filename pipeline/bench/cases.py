"""What ``secondary bench`` measures: the characters of a reference scene or of a shot.

A :class:`BenchCase` is one character of one target (a reference scene by name, or a
shot file: a USD shot, every enabled character, or a reference-scene shot) with one
material model, limited to its first ``frames`` frames. Every solve of the benchmark
starts it the same way, at rest on the first frame's rig pose, with no preroll, no
initial velocity and no restart at rig cuts (``rig_cut: null``), so that the full-space
reference and each subspace solve the same problem (the reduced solver starts at rest
and never restarts). A shot whose own settings start otherwise gets a note.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from secondary.tetmesh import TetMesh

from ..config.shot import ShotConfig, load_shot, shot_from_dict
from ..reference.scene import read_reference_scene, reference_scene_path
from ..shot.reference_shot import reference_character
from ..shot.simulate import SimCharacter
from ..shot.usd_shot import usd_characters

__all__ = ["BenchCase", "scene_cases", "shot_cases", "target_name", "RIG_PARAMETER_TOLERANCE"]

#: rig parameters are used when |J p - x_r| <= this times |x_r| on every frame
RIG_PARAMETER_TOLERANCE = 1e-9


@dataclass
class BenchCase:
    """One character of a benchmark target, with one material model.

    Attributes
    ----------
    target : str
        The scene's name or the shot's name (file names of the results).
    source : str
        The scene's JSON or the shot file.
    model : str
        The material model simulated.
    character : SimCharacter
        Started at rest (see the module docstring); ``subspace`` None.
    rig_params : (F, p) float or None
        Per frame, the rig parameters with ``X + u_r = J p`` (the reduced solve's fast
        path, as a rig with affine handles or joints gives them); None when the rig
        displacements are not of that form (a point cache), so the reduced solve is
        given ``u_r``.
    notes : list of str
    shot_subspace : SubspaceConfig or None
        The subspace the shot asks for (its iteration policy is the sweep's; its size is
        one of the configurations measured).
    """

    target: str
    source: str
    model: str
    character: SimCharacter
    rig_params: np.ndarray | None
    notes: list = field(default_factory=list)
    shot_subspace: object = None

    @property
    def label(self) -> str:
        return f"{self.target} {self.character.prim} ({self.model})"

    @property
    def n_frames(self) -> int:
        return len(self.character.frames)

    @property
    def tet_mesh(self) -> bool:
        """Whether the body is a tet mesh (subspaces need one)."""
        return isinstance(self.character.mesh, TetMesh)

    def describe(self) -> dict:
        ch = self.character
        s = ch.settings
        return {"target": self.target, "source": self.source, "character": ch.prim,
                "model": self.model, "vertices": int(ch.mesh.n_vertices),
                "tets": int(ch.mesh.n_tets) if self.tet_mesh else None,
                "render_vertices": int(ch.embedding.shape[0]), "frames": self.n_frames,
                "time_step": float(s.time_step), "momentum_leaking": bool(s.momentum_leaking),
                "rest_shape": s.rest_shape, "render_size": float(ch.render_size),
                "rig_input": "parameters" if self.rig_params is not None else "displacement",
                "material": ch.info.get("material", {}), "notes": list(self.notes)}


def target_name(text: str) -> str:
    """A file-name-safe form of a target's name."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("_") or "shot"


def _started_at_rest(ch: SimCharacter) -> tuple:
    """The character with every solve starting at rest, and a note if that changed it."""
    s = ch.settings
    notes = []
    changes = {}
    if getattr(s, "preroll", 0):
        notes.append(f"the shot's preroll of {s.preroll} frames is not run: every solve "
                     "starts at rest on the first frame")
        changes["preroll"] = 0
    if getattr(s, "initial_velocity", "rest") != "rest":
        notes.append("the shot's initial_velocity 'rig' is not used: every solve starts at "
                     "rest on the first frame")
        changes["initial_velocity"] = "rest"
    if s.rig_cut is not None:
        changes["rig_cut"] = None
    return replace(ch, settings=replace(s, **changes), subspace=None), notes


def rig_parameters(ch: SimCharacter) -> np.ndarray | None:
    """(F, p) rig parameters with ``X + u_r,f = J p_f`` on every frame, or None.

    One least-squares solve for all frames; accepted when every frame's residual is
    below :data:`RIG_PARAMETER_TOLERANCE` of its positions.
    """
    J = ch.J.toarray() if sp.issparse(ch.J) else np.asarray(ch.J, dtype=float)
    if J.ndim != 2 or J.shape[1] > J.shape[0] or J.shape[1] == 0:
        return None
    X = ch.mesh.X.ravel()
    x = np.stack([X + ch.rig_displacement(i) for i in range(len(ch.frames))], axis=1)
    p, *_ = np.linalg.lstsq(J, x, rcond=None)
    residual = np.linalg.norm(J @ p - x, axis=0)
    if not np.all(residual <= RIG_PARAMETER_TOLERANCE * np.linalg.norm(x, axis=0)):
        return None
    return np.ascontiguousarray(p.T)


def _case(target, source, ch: SimCharacter, frames: int | None, notes=()) -> BenchCase:
    if frames is not None:
        ch = replace(ch, frames=np.asarray(ch.frames)[:frames])
    asked = ch.subspace
    ch, start_notes = _started_at_rest(ch)
    model = ch.info.get("material", {}).get("model") or type(ch.material).__name__.lower()
    return BenchCase(target=target, source=str(source), model=model, character=ch,
                     rig_params=rig_parameters(ch), notes=list(notes) + start_notes,
                     shot_subspace=asked)


def _model_data(model: str | None) -> dict:
    return {} if model is None else {"defaults": {"material": {"model": model}}}


def scene_cases(scene: str, frames: int | None, models=(None,)) -> list:
    """The cases of a reference scene by name (``sphere``, ``elephant``, ``fish``): its
    first ``frames`` frames (None: all), once per model (None: the scene's own)."""
    path = reference_scene_path(scene)
    sc = read_reference_scene(path)
    n = sc.n_frames if frames is None else max(1, min(frames, sc.n_frames))
    out = []
    for model in models:
        shot = shot_from_dict({"input": str(path), "output": "unused.usdc",
                               "frames": [0, n - 1]} | _model_data(model), None)
        _, ch, _ = reference_character(shot, sc)
        out.append(_case(scene, path, ch, None))
    return out


def _with_model(shot: ShotConfig, model: str | None) -> ShotConfig:
    if model is None:
        return shot

    def over(c):
        return replace(c, material=replace(c.material, model=model))

    return replace(shot, defaults=over(shot.defaults),
                   characters=tuple(over(c) for c in shot.characters))


def shot_cases(path, frames: int | None, models=(None,)) -> tuple:
    """The cases of a shot file: every enabled character, its first ``frames`` frames,
    once per model (None: the shot's own). Returns (target name, cases, notes)."""
    path = Path(path)
    shot = load_shot(path)
    name = target_name(shot.name or path.stem)
    cases, notes = [], []
    for model in models:
        s = _with_model(shot, model)
        if s.is_reference_scene:
            enabled = (s.characters[0] if s.characters else s.defaults).enabled
            if not enabled:
                notes.append(f"{path}: the scene's body is disabled (enabled: false): "
                             "nothing to measure")
                continue
            _, ch, _ = reference_character(s)
            cases.append(_case(name, path, ch, frames))
            continue
        _, chars, stage_notes = usd_characters(s)
        for cfg, uch, sim, _sel in chars:
            if sim is None:
                notes.append(f"{uch.prim}: disabled (enabled: false): not measured")
                continue
            cases.append(_case(name, path, sim, frames, stage_notes if model is None else ()))
    return name, cases, notes
