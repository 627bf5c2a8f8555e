"""The batch file: which shots, what they share, and how they run.

::

    shots: [sh010.yaml, "seq020/*.yaml"]   # shot files or globs, relative to this file
    common:                                # optional: shot keys every shot gets unless it sets them
      solver: {tolerance: 1.0e-6}
      defaults: {material: {model: neohookean, youngs_modulus: 2.0e4}}
    preview: true                          # optional: a contact sheet after each shot
    checkpoint_every: 24                   # optional: frames between checkpoints

``common`` merges deeply into each shot's own config: where both set a mapping key the
shot's value wins, mappings merge key by key, and lists (``characters``, ``frames``) are
replaced whole. Relative paths inside ``common`` (a ``sim_mesh.path``) resolve against
the batch file; the shot's own against the shot file. The file is validated like a shot
config: unknown keys suggest the nearest valid one, and ``common`` is checked against the
shot-config keys before any shot runs. Any problem with the batch file itself is an
:class:`~pipeline.errors.InputError` (exit code 2); a bad shot file only fails that shot.
"""

from __future__ import annotations

import copy
import glob
from dataclasses import dataclass
from pathlib import Path

from pipeline.config.shot import ShotConfig, _Reader, shot_from_dict
from pipeline.config.yamlload import load_yaml
from pipeline.errors import InputError

__all__ = ["BatchConfig", "BATCH_KEYS", "load_batch", "is_batch_file", "merge_common",
           "shot_data", "load_batch_shot"]

#: the batch file's keys (public, like the shot config's)
BATCH_KEYS = ("shots", "common", "preview", "checkpoint_every")


@dataclass(frozen=True)
class BatchConfig:
    """A validated batch file.

    Attributes
    ----------
    path : Path
        The batch file (resolved).
    shots : tuple of Path
        The shot files, resolved, in the order listed (globs sorted), each once.
    common : dict
        Shot keys every shot gets unless it sets them (paths made absolute).
    preview : bool
        A contact sheet after each shot.
    checkpoint_every : int or None
        Frames between checkpoints (None: none).
    """

    path: Path
    shots: tuple
    common: dict
    preview: bool = False
    checkpoint_every: int | None = None

    @property
    def stem(self) -> str:
        return self.path.stem

    def label(self, shot: Path) -> str:
        """A shot file as the batch file names it: relative to its folder where inside it."""
        try:
            return shot.relative_to(self.path.parent).as_posix()
        except ValueError:
            return str(shot)


def is_batch_file(path) -> bool:
    """Whether a YAML file is a batch file (a mapping with ``shots`` and no ``input``);
    False for a file that cannot be read as a config at all (the shot loader then says
    why)."""
    try:
        data = load_yaml(path, "config")
    except InputError:
        return False
    return isinstance(data, dict) and "shots" in data and "input" not in data


#: keys that say the same thing two ways (a dial and the value it derives): a shot that
#: sets one replaces the other from ``common`` (docs/config.md "Dials")
ALTERNATIVES = {"jiggle": "youngs_modulus", "youngs_modulus": "jiggle"}


def merge_common(common: dict, shot: dict) -> dict:
    """``shot`` over ``common``: mappings merge key by key (the shot's value wins),
    anything else (lists included) is taken whole from the shot where it sets it. A
    shot's ``jiggle`` replaces ``common``'s ``youngs_modulus`` (and the other way
    round), and a character's ``damping`` replaces ``common``'s
    ``material.damping_ratio`` (and the other way round), as a character's keys do over
    ``defaults``."""
    out = copy.deepcopy(common)
    for k, alt in ALTERNATIVES.items():
        if k in shot:
            out.pop(alt, None)
    material = shot.get("material")
    if "damping" in shot and isinstance(out.get("material"), dict):
        out["material"].pop("damping_ratio", None)
    if isinstance(material, dict) and "damping_ratio" in material:
        out.pop("damping", None)
    for k, v in shot.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge_common(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _absolute_paths(common: dict, base: Path) -> dict:
    """``common`` with its ``sim_mesh.path`` values made absolute against ``base``."""
    out = copy.deepcopy(common)
    chars = [out.get("defaults")] + (out["characters"] if isinstance(out.get("characters"),
                                                                     list) else [])
    for c in chars:
        sm = c.get("sim_mesh") if isinstance(c, dict) else None
        if isinstance(sm, dict) and isinstance(sm.get("path"), str):
            p = Path(sm["path"]).expanduser()
            sm["path"] = str(p if p.is_absolute() else (base / p).resolve())
    return out


def _shot_files(r: _Reader, base: Path) -> tuple:
    shots = r.get("shots")
    if isinstance(shots, str):
        shots = [shots]
    if not isinstance(shots, list) or not shots:
        raise r.error("shots", "expected a list of shot files or globs, e.g. "
                               "[sh010.yaml, \"seq020/*.yaml\"]")
    out = []
    for i, item in enumerate(shots):
        if not isinstance(item, str) or not item:
            raise r.error(f"shots[{i}]", f"expected a file name or glob, got {item!r}")
        pattern = Path(item).expanduser()
        pattern = pattern if pattern.is_absolute() else base / pattern
        if glob.has_magic(item):
            found = sorted(Path(p).resolve() for p in glob.glob(str(pattern), recursive=True))
            if not found:
                raise r.error(f"shots[{i}]", f"the glob {item!r} matches no file")
        else:
            if not pattern.is_file():
                raise r.error(f"shots[{i}]", f"shot file {pattern} not found")
            found = [pattern.resolve()]
        out.extend(p for p in found if p not in out)
    return tuple(out)


def _check_common(common: dict, path: Path) -> None:
    """Refuse ``common`` keys or values no shot could accept, naming ``common.KEY``."""
    trial = {"input": "in.usd", "output": "out.usdc"} | common
    try:
        shot_from_dict(trial, path)
    except InputError as err:
        key = f"common.{err.key}" if err.key else "common"
        raise InputError(err.message, path, key) from None


def load_batch(path) -> BatchConfig:
    """Read and validate a batch file.

    Raises
    ------
    InputError
        The file is missing, not YAML, has an unknown or malformed key, names a shot
        file that does not exist or a glob that matches none.
    """
    path = Path(path).resolve()
    data = load_yaml(path, "batch file")
    r = _Reader(data, path, "")
    r.check_keys(BATCH_KEYS)
    if "shots" not in r.data:
        raise InputError("missing required key 'shots' (the shot files or globs to run)", path)
    shots = _shot_files(r, path.parent)
    common = r.get("common") or {}
    if not isinstance(common, dict):
        raise r.error("common", f"expected a mapping of shot keys, got {common!r}")
    common_reader = _Reader(common, path, "common")
    common_reader.check_keys(ShotConfig.KEYS)
    for k in ("input", "output"):
        if k in common:
            raise common_reader.error(k, f"'{k}' differs per shot: set it in each shot file")
    _check_common(common, path)
    return BatchConfig(path=path, shots=shots, common=_absolute_paths(common, path.parent),
                       preview=r.boolean("preview", False),
                       checkpoint_every=r.integer("checkpoint_every", None, minimum=1))


def shot_data(batch: BatchConfig, shot_path: Path) -> dict:
    """A shot file's data with ``common`` merged in (raises InputError for a bad file)."""
    data = load_yaml(Path(shot_path), "shot config")
    if not isinstance(data, dict):
        raise InputError(f"expected a mapping of shot keys, got {type(data).__name__}",
                         shot_path)
    return merge_common(batch.common, data)


def load_batch_shot(batch: BatchConfig, shot_path: Path) -> ShotConfig:
    """One shot of the batch as it runs: merged, validated, with the batch's run settings."""
    shot = shot_from_dict(shot_data(batch, shot_path), shot_path)
    return shot.with_overrides(checkpoint_every=batch.checkpoint_every)
