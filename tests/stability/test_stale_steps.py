"""A kept factorisation's step is not crawled along (``STALE_MIN_ALPHA``).

Scene: the mirrored neo-Hookean bar of ``test_stopping`` (inversion-aware Newton, the
factorisation kept across iterations and frames), where a kept factorisation's steps
meet the inversion-free bound: without the rule, eight of them were taken at 1% to 4%
of their length.
"""

import importlib

import numpy as np
import pytest

from secondary.newton import NewtonSettings
from secondary.solver import Solver, SolverSettings

from .test_stopping import NH, _bar, _mirror

newton_module = importlib.import_module("secondary.newton")
solver_module = importlib.import_module("secondary.solver")


def _run(monkeypatch, min_alpha):
    """Every Newton result of 8 frames, and the secondary motion after each frame."""
    monkeypatch.setattr(newton_module, "STALE_MIN_ALPHA", min_alpha)
    results, newton = [], newton_module.newton

    def recorded(*args, **kwargs):
        results.append(newton(*args, **kwargs))
        return results[-1]

    monkeypatch.setattr(solver_module, "newton", recorded)
    bar = _bar()
    s = Solver(bar.mesh, NH, bar.J, SolverSettings(
        time_step=1 / 24, newton=NewtonSettings(inversion_aware=True)))
    frames = []
    for f in range(8):
        assert s.step(_mirror(bar, f)).converged, f
        frames.append(s.u_c.copy())
    return results, frames, s.size


def _short_stale(results, below):
    return [a for r in results for a, stale in zip(r.alphas, r.stale) if stale and a < below]


def test_a_kept_factorisations_short_step_is_followed_by_a_fresh_one(monkeypatch):
    """Pass: no step of a kept factorisation is taken at less than STALE_MIN_ALPHA^2 of
    its length (a quarter of a start that was at least a quarter), and each taken below
    STALE_MIN_ALPHA is the last on its factorisation; with the rule off (0) some step
    was taken at under 1/16 (the test sees the crawl it forbids)."""
    alpha = newton_module.STALE_MIN_ALPHA
    assert alpha == pytest.approx(0.25)
    results, _, _ = _run(monkeypatch, alpha)
    assert not _short_stale(results, alpha ** 2)
    for r in results:
        for i, (a, stale) in enumerate(zip(r.alphas[:-1], r.stale[:-1])):
            if stale and a < alpha:
                assert not r.stale[i + 1], (i, a)
    off, _, _ = _run(monkeypatch, 0.0)
    assert _short_stale(off, alpha ** 2)


def test_the_rule_changes_no_frame_beyond_the_tolerance(monkeypatch):
    """Pass: the secondary motion of every frame with the rule and without it agree to
    twice Newton's tolerance (1e-6 of the body's size): the rule changes which
    Hessian a step uses, not the minimiser."""
    _, on, size = _run(monkeypatch, newton_module.STALE_MIN_ALPHA)
    _, off, _ = _run(monkeypatch, 0.0)
    for f, (a, b) in enumerate(zip(on, off)):
        assert np.abs(a - b).max() <= 2e-6 * size, f
