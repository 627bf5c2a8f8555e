"""Running a shot: the dispatcher from a shot config to the runner of its kind of input.

USD caches go to :mod:`pipeline.usdshot`, reference scenes (``.json``) to
:mod:`pipeline.refshot`; both build their characters and call
:func:`pipeline.simulate.simulate`, then write the cache and the report.
"""

from __future__ import annotations

from typing import Callable

from .config import ShotConfig
from .refshot import run_reference_shot
from .usdshot import run_usd_shot

__all__ = ["run_shot"]


def run_shot(shot: ShotConfig, progress_factory: Callable | None = None) -> dict:
    """Simulate a shot, write its cache and report; returns the report.

    ``progress_factory(label)`` may return a callable ``(done, total)`` for progress.
    """
    if shot.is_reference_scene:
        return run_reference_shot(shot, progress_factory)
    return run_usd_shot(shot, progress_factory)
