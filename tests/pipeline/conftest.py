"""Fixtures shared by the pipeline tests."""

from __future__ import annotations

import pytest


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail if a shot gets as far as simulating (for input a runner must refuse first)."""
    import pipeline.shot.reference_shot
    import pipeline.shot.usd_shot

    def refuse(*args, **kwargs):
        raise AssertionError("simulated a shot that should have been refused")

    monkeypatch.setattr(pipeline.shot.usd_shot, "simulate", refuse)
    monkeypatch.setattr(pipeline.shot.reference_shot, "simulate", refuse)
