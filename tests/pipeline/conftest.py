"""Fixtures shared by the pipeline tests."""

from __future__ import annotations

import pytest


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail if a shot gets as far as simulating (for input a runner must refuse first)."""
    import pipeline.refshot
    import pipeline.usdshot

    def refuse(*args, **kwargs):
        raise AssertionError("simulated a shot that should have been refused")

    monkeypatch.setattr(pipeline.usdshot, "simulate", refuse)
    monkeypatch.setattr(pipeline.refshot, "simulate", refuse)
