"""A rig that teleports: detected, the secondary motion restarted, reported; never a
traceback or a lost shot.

Scene: the thick bar (momentum leaking on, strain from the rig's shape, as a USD shot
defaults to) whose far handle, or the whole rig, jumps by 10 body sizes at frame 10.
"""

import json

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.output.report import report_path
from pipeline.demo.shot import build_teleported_demo_cache
from secondary.solver import SimulationError, Solver, SolverSettings
from tests.conftest import write_shot
from pipeline.demo.bars import Bar, affine, material

CUT = 10


def _teleport(bar, f, which):
    jump = np.array([10.0 * bar.size, 0.0, 0.0]) if f >= CUT else np.zeros(3)
    wobble = np.array([0.0, 0.3 * np.sin(f / 3.0), 0.0])
    return bar.rig(affine(t=jump if which == "both" else np.zeros(3)), affine(t=jump + wobble))


def _bar():
    return Bar(cells=(6, 2, 2), length=3.0, width=0.6)


SETTINGS = dict(time_step=1 / 24, rest_shape="rig", momentum_leaking=True)


@pytest.mark.parametrize("which", ["one", "both"])
@pytest.mark.parametrize("model", ["arap", "neohookean"])
def test_a_teleport_restarts_the_secondary_motion_at_that_frame(model, which):
    """Pass: every frame is finite and converged, the frame of the jump (and only it)
    lists the intervention ``rig_cut`` with a warning, its secondary displacement is 0
    (restarted at rest on the rig) and later frames stay below a third of the body's
    size."""
    bar = _bar()
    s = Solver(bar.mesh, material(model, 1e5, 0.4), bar.J, SolverSettings(**SETTINGS))
    res = [s.step(_teleport(bar, f, which)) for f in range(CUT + 4)]
    assert all(np.all(np.isfinite(r.u_c)) and r.converged for r in res)
    assert [f for f, r in enumerate(res) if r.interventions] == [CUT]
    assert res[CUT].interventions == ["rig_cut"]
    assert any("jumped" in w and "rig_cut" in w for w in res[CUT].warnings)
    assert res[CUT].secondary_displacement < 1e-12
    assert max(r.secondary_displacement for r in res) < 0.34


def test_without_the_cut_test_a_teleport_tears_the_body():
    """Pass (that the case can fail): with ``rig_cut=None`` the jump's velocity carries on
    and the body's surface is left behind by more than twice its size (measured: 10
    body sizes), or the frame fails outright."""
    bar = _bar()
    s = Solver(bar.mesh, material("arap", 1e5, 0.4), bar.J,
               SolverSettings(rig_cut=None, **SETTINGS))
    try:
        torn = max(s.step(_teleport(bar, f, "one")).secondary_displacement
                   for f in range(CUT + 2))
    except SimulationError:
        torn = np.inf
    assert torn > 2.0


def test_the_cut_threshold_is_a_setting():
    """Pass: a jump of 10 body sizes is no cut at ``rig_cut=20``; ``rig_jump`` measures it
    in body sizes."""
    bar = _bar()
    s = Solver(bar.mesh, material("arap"), bar.J, SolverSettings(time_step=1 / 24, rig_cut=20.0,
                                                                 momentum_leaking=True))
    for f in range(CUT):
        s.step(_teleport(bar, f, "both"))
    assert s.rig_jump(_teleport(bar, CUT, "both")) == pytest.approx(10.0, rel=1e-3)
    assert "rig_cut" not in s.step(_teleport(bar, CUT, "both")).interventions
    with pytest.raises(ValueError, match="rig_cut"):
        SolverSettings(time_step=1 / 24, rig_cut=0.0)


@pytest.mark.parametrize("start,how", [
    ({}, "at rest on the rig"), ({"initial_velocity": "rig"}, "moving with the rig"),
    ({"preroll": 3}, "after a preroll of 3 frames"),
    # the subspace's fast path: the jump read at its sample vertices, the restart from
    # the rig's parameters (or, after a preroll, from the straight paths' displacements)
    ({"subspace": {"modes": 4, "clusters": 20}}, "at rest on the rig"),
    ({"subspace": {"modes": 4, "clusters": 20}, "preroll": 3}, "after a preroll of 3 frames")],
    ids=["rest", "rig_velocity", "preroll", "subspace", "subspace_preroll"])
def test_a_teleporting_usd_shot_exits_0_with_the_intervention_in_its_report(tmp_path, start,
                                                                           how):
    """Pass: ``secondary run`` on the demo character teleported by 10 body sizes at frame 6
    exits 0, writes its cache, and the report lists ``rig_cut`` at frame 6 only, with a
    warning that names the frame and how the motion restarted (as ``initial_velocity``
    and ``preroll`` say); every frame converged and its secondary displacement is finite
    and below the body's size."""
    prim = build_teleported_demo_cache(tmp_path / "anim.usdc")
    shot = write_shot(tmp_path / "shot.yaml", input="anim.usdc", output="out.usdc",
                      characters=[{"prim": prim, "sim_mesh": {"type": "voxel", "resolution": 5}}
                                  | start])
    assert main(["run", str(shot)]) == 0
    rep = json.loads(report_path(tmp_path / "out.usdc").read_text())
    (ch,) = rep["characters"]
    cut = [i for i, iv in enumerate(ch["interventions"]) if "rig_cut" in iv]
    assert cut == [5], ch["interventions"]
    assert any(w.startswith("frame 6: ") and "rig_cut" in w and how in w
               for w in ch["warnings"]), ch["warnings"]
    assert all(ch["converged"])
    assert all(np.isfinite(d) and d < 1.0 for d in ch["secondary_displacement"])
