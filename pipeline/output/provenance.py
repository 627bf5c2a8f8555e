"""What a shot's result depends on, recorded beside it, and whether an output is up to date.

A result is decided by three things, and each is recorded in the cache (customLayerData)
and in its report:

- the effective config (:meth:`pipeline.config.shot.ShotConfig.effective_config`: the config's
  data with command-line overrides such as ``--frames``, and a batch's ``common`` merged
  in), as ``config_sha256``;
- the content of every file the shot reads: each layer the input stage opens
  (:func:`pipeline.usd.stage_files`: sublayers, references, payloads, clips, USDZ
  packages), sim-mesh files, and for a reference scene its JSON and the files it names,
  as ``inputs`` (path -> sha256) and their digest ``inputs_sha256``;
- the tool's version.

An output is up to date when its report exists, the report's ``cache_sha256`` is the
digest of the cache beside it (they are a pair), and the three records equal what the
shot would record now.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path

from ..config.shot import ShotConfig
from ..errors import InputError
from ..files.digest import file_sha256
from .report import report_path
from .versions import tool_version

__all__ = ["Provenance", "provenance_of", "provenance_of_overrides", "shot_input_files", "UpToDate", "up_to_date"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Provenance:
    """What a shot's result depends on.

    Attributes
    ----------
    config_sha256 : str
        sha256 of the effective config.
    inputs : dict
        ``{absolute path: sha256 of its bytes}`` of every file the shot reads.
    tool_version : str
    overrides : dict
        The command-line overrides in the effective config (for the report).
    """

    config_sha256: str
    inputs: dict
    tool_version: str
    overrides: dict

    @property
    def inputs_sha256(self) -> str:
        """One digest of all the inputs (their paths and digests)."""
        text = json.dumps(sorted(self.inputs.items()))
        return hashlib.sha256(text.encode()).hexdigest()

    def layer_data(self) -> dict:
        """customLayerData entries of the cache."""
        return {"secondary:config_sha256": self.config_sha256,
                "secondary:inputs_sha256": self.inputs_sha256,
                "secondary:version": self.tool_version}

    def report_data(self) -> dict:
        """The report's ``provenance`` entry."""
        return {"config_sha256": self.config_sha256, "overrides": dict(self.overrides),
                "inputs": dict(self.inputs), "inputs_sha256": self.inputs_sha256,
                "tool_version": self.tool_version}


def _reference_scene_files(json_path: Path) -> list[Path]:
    """A reference scene's JSON, every file its string values name beside it, and its
    ``.obj`` render surface."""
    files = [json_path]
    try:
        data = json.loads(json_path.read_text())
    except (OSError, ValueError):
        return files
    names = [v for v in data.values() if isinstance(v, str)] if isinstance(data, dict) else []
    for name in names + [f"{json_path.stem}.obj"]:
        p = json_path.parent / name
        if p.is_file():
            files.append(p.resolve())
    return files


def shot_input_files(shot: ShotConfig, stage=None) -> list[Path]:
    """Every file the shot reads, resolved, sorted, each once (a file that does not exist
    is left out: reading the shot will say so). ``stage``: the input stage when it is
    already open (not opened again).

    Raises
    ------
    InputError
        The input stage is missing or cannot be read as USD.
    """
    if shot.is_reference_scene:
        files = _reference_scene_files(shot.input.resolve())
    else:
        from .. import usd

        files = usd.stage_files(shot.input if stage is None else stage)
    for cfg in (shot.defaults, *shot.characters):
        if cfg.sim_mesh.type == "file" and cfg.sim_mesh.path is not None:
            files.append(Path(cfg.sim_mesh.path).resolve())
    return sorted({f for f in files if f.is_file()})


def provenance_of(shot: ShotConfig, stage=None) -> Provenance:
    """The shot's :class:`Provenance` now (hashes every file it reads; ``stage``: the
    input stage when it is already open)."""
    inputs = {}
    for p in shot_input_files(shot, stage):
        try:
            inputs[str(p)] = file_sha256(p)
        except OSError as err:
            raise InputError(f"cannot read a file the shot needs: {err.strerror}", p) from None
    return Provenance(config_sha256=shot.digest(), inputs=inputs, tool_version=tool_version(),
                      overrides=provenance_of_overrides(shot))


def provenance_of_overrides(shot: ShotConfig) -> dict:
    """The command-line overrides that are part of the effective config (not ``output``)."""
    return {k: v for k, v in shot.overrides.items() if k != "output"}


@dataclass(frozen=True)
class UpToDate:
    """Whether an output is up to date, and why not."""

    current: bool
    reason: str

    def __bool__(self) -> bool:
        return self.current


def _changed_inputs(old: dict, new: dict) -> str:
    changed = sorted(p for p in set(old) | set(new) if old.get(p) != new.get(p))
    names = ", ".join(Path(p).name for p in changed[:3]) + (" ..." if len(changed) > 3 else "")
    return f"input changed ({names})"


def up_to_date(shot: ShotConfig, provenance: Provenance | None = None) -> UpToDate:
    """Whether ``shot.output`` and its report are what running ``shot`` would write now.

    Never raises for a missing or unreadable output or report (that is "not up to
    date"); raises InputError when the shot's own inputs cannot be read.
    """
    out = Path(shot.output)
    if not out.is_file():
        return UpToDate(False, "no output yet")
    if not report_path(out).is_file():  # nor a named pipe, which would block the read
        return UpToDate(False, "no readable report beside the output")
    try:
        report = json.loads(report_path(out).read_text())
    except (OSError, ValueError):
        return UpToDate(False, "no readable report beside the output")
    rec = report.get("provenance") if isinstance(report, dict) else None
    if not isinstance(rec, dict) or "cache_sha256" not in report:
        return UpToDate(False, "the report records no provenance (an older run)")
    try:
        if report["cache_sha256"] != file_sha256(out):
            return UpToDate(False, "the cache is not the one its report describes")
    except OSError:
        return UpToDate(False, "the output cannot be read")
    prov = provenance or provenance_of(shot)
    if rec.get("config_sha256") != prov.config_sha256:
        return UpToDate(False, "the effective config changed")
    if rec.get("inputs_sha256") != prov.inputs_sha256:
        return UpToDate(False, _changed_inputs(rec.get("inputs") or {}, prov.inputs))
    if rec.get("tool_version") != prov.tool_version:
        return UpToDate(False, f"the tool's version changed ({rec.get('tool_version')} -> "
                               f"{prov.tool_version})")
    return UpToDate(True, "up to date")
