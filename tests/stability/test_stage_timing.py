"""Stages whose time and units are not the demo's: 60 fps, centimetres, time samples off
the integer frames (as exported caches have), and a gap in the samples.

Each case runs the demo character (coarse sim mesh, a few frames) through
``secondary run`` and states its pass condition: finite output, every frame converged,
the constraint residual below 1e-8 relative, and where the physics is the same, the same
motion relative to the body's size.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.config.shot import load_shot
from pipeline.demo.character import build_demo_character
from pipeline.shot.run import run_shot
from pipeline.demo.shot import demo_asset
from pipeline.usd import JointAnimation, rendered_points, write_skel_asset
from tests.conftest import write_shot

#: the constraint must hold whatever the stage's timing and units
RESIDUAL_TOL = 1e-8
FRAMES = 8


def _asset(path, *, fps=24.0, meters_per_unit=None, times=None):
    """The demo character as a UsdSkel cache, rescaled to ``meters_per_unit`` and sampled
    at ``times`` (default 1..FRAMES)."""
    c = build_demo_character()
    mpu = c.meters_per_unit if meters_per_unit is None else meters_per_unit
    k = c.meters_per_unit / mpu  # stage units per demo unit

    def scaled(M):
        M = np.array(M, dtype=float)
        M[..., 3, :3] *= k
        return M

    local = scaled(c.local_transforms)[:FRAMES]
    times = list(range(1, FRAMES + 1)) if times is None else list(times)
    return write_skel_asset(path, demo_asset(
        points=np.asarray(c.points) * k, bind_transforms=scaled(c.bind_transforms),
        rest_transforms=scaled(c.rest_transforms),
        animation=JointAnimation(local_transforms=local[:len(times)], frames=times),
        time_codes_per_second=fps, meters_per_unit=mpu))


def _run(tmp_path, name, **asset):
    cache = tmp_path / f"{name}.usdc"
    prim = _asset(cache, **asset)
    shot = write_shot(tmp_path / f"{name}.yaml", input=cache, output=tmp_path / f"{name}_out.usdc",
                      characters=[{"prim": prim, "sim_mesh": {"type": "voxel", "resolution": 6},
                                   "material": {"model": "arap", "youngs_modulus": 2.0e4,
                                                "poisson_ratio": 0.45, "density": 1000}}])
    rep = run_shot(load_shot(shot))
    (c,) = rep["characters"]
    assert all(c["converged"]), name
    assert max(c["constraint_residual"]) < RESIDUAL_TOL, name
    _, points = rendered_points(tmp_path / f"{name}_out.usdc")
    assert all(np.all(np.isfinite(p)) for p in points.values()), name
    return rep, c


def test_60_fps_stage_uses_its_time_step(tmp_path):
    """Pass: dt = 1/60 s in the report; finite, converged, constraint kept."""
    rep, c = _run(tmp_path, "fps60", fps=60.0)
    assert rep["solver"][c["prim"]]["time_step"] == pytest.approx(1 / 60)
    assert len(c["ms_per_frame"]) == FRAMES


def test_centimetre_stage_moves_as_the_metre_stage(tmp_path):
    """Pass: the same character in cm (metersPerUnit 0.01) and in m moves by the same
    fraction of its size every frame (material in SI either way)."""
    _, m = _run(tmp_path, "metres", meters_per_unit=1.0)
    _, cm = _run(tmp_path, "centimetres", meters_per_unit=0.01)
    np.testing.assert_allclose(cm["secondary_displacement"], m["secondary_displacement"],
                               rtol=1e-5, atol=1e-9)
    assert max(m["secondary_displacement"]) > 1e-4  # it moves


def test_time_samples_off_the_integer_frames(tmp_path):
    """Pass: samples at k * 1.0000000521 (an exporter's rounding) run like integer ones:
    every frame simulated once, finite, converged."""
    times = [k * 1.0000000521 for k in range(1, FRAMES + 1)]
    _, off = _run(tmp_path, "off", times=times)
    _, on = _run(tmp_path, "on")
    assert len(off["ms_per_frame"]) == len(on["ms_per_frame"]) == FRAMES
    np.testing.assert_allclose(off["secondary_displacement"], on["secondary_displacement"],
                               rtol=1e-4, atol=1e-9)


def test_a_gap_in_the_samples_is_interpolated_not_skipped(tmp_path):
    """Pass: with the samples of frame 5 missing, the stage's integer frames are still all
    simulated (UsdSkel interpolates the gap), evenly spaced, finite and converged."""
    times = [1, 2, 3, 4, 6, 7, 8]
    rep, c = _run(tmp_path, "gap", times=times)
    assert rep["frames"] == [1.0, 8.0] and len(c["ms_per_frame"]) == FRAMES
