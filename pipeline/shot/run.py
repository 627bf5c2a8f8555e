"""Running a shot: the dispatcher from a shot config to the runner of its kind of input.

USD caches go to :mod:`pipeline.shot.usd_shot`, reference scenes (``.json``) to
:mod:`pipeline.shot.reference_shot`; both build their characters and call
:func:`pipeline.shot.simulate.simulate`, then write the cache and the report. Around them,
:func:`run_shot` holds the output's lock (:mod:`pipeline.output.lock`: one run at a time
writes an output), records what the result depends on (:mod:`pipeline.output.provenance`),
resumes from and saves checkpoints (:mod:`pipeline.output.checkpoint`), and publishes the cache
with its report (:mod:`pipeline.output.pair`).
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Callable

from .. import usd
from ..output.checkpoint import ShotCheckpoint, checkpoint_key, checkpoint_path
from ..config.shot import ShotConfig
from ..output.provenance import provenance_of, provenance_of_overrides
from ..output.lock import OutputLock
from ..output.pair import OutputPair
from .reference_shot import run_reference_shot
from .context import ShotRun
from .usd_shot import run_usd_shot

__all__ = ["run_shot"]

log = logging.getLogger(__name__)


def _continued(shot: ShotConfig, checkpoint: ShotCheckpoint) -> ShotConfig:
    """``--frames 25:48`` after a run of ``--frames 1:24`` that left its checkpoint: the
    frames 1:48, the first 24 from the checkpoint (the same as one run of 1:48)."""
    span = checkpoint.span()
    if span is None or shot.frames is None:
        return shot
    first, last_done = span
    step = checkpoint.frame_step()
    a, b = shot.frames
    if first < a <= last_done + step * (1 + 1e-9):
        log.info("continuing the checkpoint %s (frames %g to %g): simulating %g:%g",
                 checkpoint.path, first, last_done, first, b)
        return shot.with_overrides(frames=(first, b))
    return shot


def run_shot(shot: ShotConfig, progress_factory: Callable | None = None,
             resume: bool = True) -> dict:
    """Simulate a shot, write its cache and report; returns the report.

    ``progress_factory(label)`` may return a callable ``(done, total)`` for progress.
    With ``shot.checkpoint_every`` the run saves checkpoints beside the output and, when
    ``resume``, continues from one that matches; the checkpoint is removed once the
    shot's whole frame range is done. A second run of the same output while this one
    holds its lock raises :class:`pipeline.output.lock.OutputLocked` (exit code 2) at
    once, before simulating.
    """
    stage = None if shot.is_reference_scene else usd.open_stage(shot.input)  # once a run
    usd.check_output_path(shot.output, shot.input, stage)  # before the lock makes its folder
    with OutputLock(shot.output):
        return _run_locked(shot, stage, progress_factory, resume)


def _run_locked(shot: ShotConfig, stage, progress_factory, resume: bool) -> dict:
    """:func:`run_shot` once the output's lock is held."""
    provenance = provenance_of(shot, stage)
    checkpoint = None
    if shot.checkpoint_every is not None:
        checkpoint = ShotCheckpoint.open(shot.output, checkpoint_key(shot, provenance),
                                         shot.checkpoint_every, resume=resume)
        continued = _continued(shot, checkpoint)
        if continued is not shot:
            shot = continued
            provenance = replace(provenance, config_sha256=shot.digest(),
                                 overrides=provenance_of_overrides(shot))
    pair = OutputPair(shot.output)
    pair.clean_stale()
    run = ShotRun(provenance=provenance, checkpoint=checkpoint, pair=pair, stage=stage)
    runner = run_reference_shot if shot.is_reference_scene else run_usd_shot
    with pair:
        report = runner(shot, progress_factory, run)
        pair.commit()
    usd.reload_layer(shot.output)
    if run.last_frame is not None and report["frames"][1] >= run.last_frame - 1e-9:
        if checkpoint is not None:
            checkpoint.remove()
        elif checkpoint_path(shot.output).exists():
            ShotCheckpoint(checkpoint_path(shot.output), "", None).remove()
    return report
