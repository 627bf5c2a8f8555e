"""From a batch file to the jobs to run: each shot validated, up-to-date ones skipped,
the rest ordered longest first.

A job is plain data (a dict that JSON and pickle carry to a worker process or a Dask
worker)::

    {"kind": "shot", "id": 3, "label": "seq020/sh010.yaml", "shot": "/abs/seq020/sh010.yaml",
     "config": {...merged shot config...}, "checkpoint_every": 24, "output": "/abs/out.usdc",
     "log": "/abs/night.logs/seq020--sh010.log", "cost": 5.3e5,
     "preview": {"kind": "preview", ...} or None}

The cost that orders the jobs is frames times sim vertices: the previous report's counts
where there is one, else an estimate from the config (a voxel lattice's size from its
resolution) and the stage's frame range.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from pipeline.config.shot import ShotConfig, shot_from_dict
from pipeline.errors import InputError
from pipeline.output.provenance import up_to_date
from pipeline.output.report import report_path

from .config import BatchConfig, shot_data

__all__ = ["plan_batch", "shot_from_job", "estimate_cost", "contact_sheet_path", "log_path",
           "entry", "ENTRY_DEFAULTS", "ms_per_frame"]

log = logging.getLogger(__name__)

#: sim vertices assumed for a sim mesh whose size is not known before it is built
UNKNOWN_SIM_VERTICES = 1000
#: frames assumed when neither the config nor the input says
UNKNOWN_FRAMES = 100
#: share of a voxel lattice's bounding box that a character typically fills
VOXEL_FILL = 0.4


def contact_sheet_path(output) -> Path:
    """``out/sh010.usdc`` -> ``out/sh010.usdc.contact.png``."""
    output = Path(output)
    return output.with_name(output.name + ".contact.png")


def log_path(log_dir: Path, label: str) -> Path:
    """``seq020/sh010.yaml`` -> ``LOG_DIR/seq020--sh010.log``."""
    stem = label[:-5] if label.endswith(".yaml") else label.rsplit(".", 1)[0]
    safe = stem.replace("/", "--").replace("\\", "--").lstrip(".-") or "shot"
    return log_dir / f"{safe}.log"


def shot_from_job(job: dict) -> ShotConfig:
    """The shot a job runs (the worker and the planner build it the same way)."""
    shot = shot_from_dict(job["config"], Path(job["shot"]))
    return shot.with_overrides(checkpoint_every=job.get("checkpoint_every"))


#: the keys of every summary entry, in order, with their values where a shot did not say
ENTRY_DEFAULTS = {"wall_s": 0.0, "message": "", "ms_per_frame": None, "log": None,
                  "attempts": 0, "startup_s": None}


def entry(label_path, status: str, output=None, frames=None, message: str = "",
          **extra) -> dict:
    """A summary entry: every row has the same keys (`ENTRY_DEFAULTS`), whatever its
    status; ``extra`` sets the others (``wall_s``, ``log``, ``attempts``, ...)."""
    head = {"shot": str(label_path), "status": status,
            "output": None if output is None else str(output), "frames": frames}
    return head | ENTRY_DEFAULTS | {"message": message} | extra


def ms_per_frame(report: dict):
    """Mean solve time per frame over a report's characters (ms), or None."""
    chars = [c for c in report.get("characters", []) if isinstance(c, dict)]
    n = max((len(c.get("ms_per_frame", [])) for c in chars), default=0)
    if not n:
        return None
    return round(sum(sum(c.get("ms_per_frame", [])) for c in chars) / n, 3)


def _previous_report(output) -> dict | None:
    if not report_path(output).is_file():  # nor a named pipe, which would block the read
        return None
    try:
        data = json.loads(report_path(output).read_text())
        return data if isinstance(data, dict) else None
    except (OSError, ValueError):
        return None


def estimate_cost(shot: ShotConfig) -> float:
    """Frames times sim vertices, for ordering (a relative number, not seconds)."""
    prev = _previous_report(shot.output)
    vertices = None
    if prev:
        counts = [c.get("sim_mesh", {}).get("vertices") for c in prev.get("characters", [])
                  if isinstance(c, dict)]
        if counts and all(isinstance(v, int) for v in counts):
            vertices = sum(counts)
    if vertices is None:
        chars = shot.characters or (shot.defaults,)
        vertices = 0
        for c in chars:
            if c.sim_mesh.type == "voxel" and not shot.is_reference_scene:
                vertices += VOXEL_FILL * (c.sim_mesh.resolution + 1) ** 3
            else:
                vertices += UNKNOWN_SIM_VERTICES
    if shot.frames is not None:
        frames = shot.frames[1] - shot.frames[0] + 1
    elif prev and isinstance(prev.get("frames"), list) and len(prev["frames"]) == 2:
        frames = prev["frames"][1] - prev["frames"][0] + 1
    elif not shot.is_reference_scene:
        from pipeline import usd

        try:
            info = usd.stage_info(shot.input)
            frames = info.end - info.start + 1 if info.start is not None else UNKNOWN_FRAMES
        except InputError:
            frames = UNKNOWN_FRAMES
    else:
        frames = UNKNOWN_FRAMES
    return float(max(frames, 1) * max(vertices, 1))


def _preview_job(job_id: int, label: str, output: Path, log: Path) -> dict:
    return {"kind": "preview", "id": job_id, "label": label, "cache": str(output),
            "out": str(contact_sheet_path(output)), "log": str(log)}


def _preview_current(output: Path) -> bool:
    sheet = contact_sheet_path(output)
    return sheet.is_file() and output.is_file() and \
        sheet.stat().st_mtime_ns >= output.stat().st_mtime_ns


def plan_batch(batch: BatchConfig, force: bool, log_dir: Path):
    """The jobs to run and the entries already decided.

    Returns
    -------
    jobs : list of dict
        Shot jobs, longest first, and preview jobs of skipped shots whose contact sheet
        is missing or older than the output.
    decided : dict
        ``{shot path: summary entry}`` of the shots that fail before running (a bad
        config, an output another shot writes too) or are skipped (up to date).
    """
    jobs, decided, outputs = [], {}, {}
    for i, path in enumerate(batch.shots):
        label = batch.label(path)
        logf = log_path(log_dir, label)
        try:
            data = shot_data(batch, path)
            job = {"kind": "shot", "id": i, "label": label, "shot": str(path), "config": data,
                   "checkpoint_every": batch.checkpoint_every, "log": str(logf)}
            shot = shot_from_job(job)
        except InputError as err:
            decided[str(path)] = entry(path, "failed", message=str(err), log=str(logf))
            continue
        out = Path(shot.output).resolve()
        if out in outputs:
            decided[str(path)] = entry(
                path, "failed", out, message=f"{out} is also the output of "
                f"{batch.label(outputs[out])}: give each shot its own 'output'", log=str(logf))
            continue
        outputs[out] = path
        if not force:
            try:
                current = up_to_date(shot)
            except InputError as err:
                decided[str(path)] = entry(path, "failed", out, message=str(err), log=str(logf))
                continue
            if current:
                prev = _previous_report(out) or {}
                decided[str(path)] = entry(path, "skipped", out, prev.get("frames"),
                                           "up to date (--force reruns it)", log=str(logf),
                                           ms_per_frame=ms_per_frame(prev))
                if batch.preview and not _preview_current(out):
                    jobs.append(_preview_job(i, label, out, logf))
                continue
            log.info("%s: %s", label, current.reason)
        job["output"] = str(out)
        job["cost"] = estimate_cost(shot)
        job["preview"] = _preview_job(i, label, out, logf) if batch.preview else None
        jobs.append(job)
    jobs.sort(key=lambda j: -j.get("cost", 0.0))
    return jobs, decided
