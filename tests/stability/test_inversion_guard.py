"""With ``rest_shape: rig`` the inversion guard and the inverted-element count measure
from the rig's shape: an element the rig turns inside out is neither counted nor left
unguarded.

Scene: the 3 m bar mirrored along x by its rig (every tet inverted from rest).
"""

import numpy as np

from secondary.elastic import ElasticEnergy
from secondary.solver import Solver, SolverSettings
from pipeline.demo.bars import Bar, affine, material


def _mirrored():
    bar = Bar(cells=(4, 1, 1))
    M = affine(np.diag([-1.0, 1.0, 1.0]), (3.0, 0.0, 0.0))
    return bar, bar.rig(M, M)


def test_inverted_elements_are_counted_from_the_reference_shape():
    """Pass: the mirrored bar has every tet inverted from rest and none from the rig's
    shape; squashing it further through itself along x (from the rig's shape) inverts
    every tet from the rig's shape again."""
    bar, u_r = _mirrored()
    e = ElasticEnergy(bar.mesh, material("neohookean"))
    x = bar.X0 + u_r
    assert len(e.inverted(x)) == bar.mesh.n_tets
    e.set_reference(x)
    assert len(e.inverted(x)) == 0
    centre = x.reshape(-1, 3).mean(axis=0)
    y = (x.reshape(-1, 3) - centre) * [-0.5, 1.0, 1.0] + centre
    assert len(e.inverted(y.ravel())) == bar.mesh.n_tets


def test_the_inversion_guard_limits_steps_from_the_rigs_shape():
    """Pass: from the mirrored rig shape, a step that would squash the bar through itself
    is cut to under 1 (no tet falls below 10% of its volume) when strain is measured from
    the rig's shape; measured from rest, every tet is already inverted and the step is
    not limited (the guard was blind there)."""
    bar, u_r = _mirrored()
    e = ElasticEnergy(bar.mesh, material("neohookean"))
    x = bar.X0 + u_r
    centre = x.reshape(-1, 3).mean(axis=0)
    d = ((x.reshape(-1, 3) - centre) * [-1.5, 0.0, 0.0]).ravel()  # to -0.5 x along x
    assert e.max_feasible_step(x, d) == 1.0
    e.set_reference(x)
    a = e.max_feasible_step(x, d)
    assert 0.5 < a < 0.7  # det falls as (1 - 1.5 a): 10% of it at a = 0.6


def test_a_rig_that_inverts_the_body_reports_no_inversion_with_the_rigs_rest_shape():
    """Pass: the bar mirrored by its rig over 6 frames, neo-Hookean with
    ``rest_shape="rig"``, converges every frame and reports 0 inverted elements (it was
    every tet: the count measured from rest); with ``rest_shape="rest"``, where the
    physics pulls the bar back towards its rest shape, it counts the tets still inverted
    from rest (measured 4 of 24)."""
    bar = Bar(cells=(4, 1, 1))
    frames = []
    for f in range(6):
        s = 1.0 - 2.0 * min(f / 3.0, 1.0)
        M = affine(np.diag([s, 1.0, 1.0]), (1.5 * (1.0 - s), 0.0, 0.0))
        frames.append(bar.rig(M, M))
    counts = {}
    for rest_shape in ("rig", "rest"):
        solver = Solver(bar.mesh, material("neohookean"), bar.J,
                        SolverSettings(time_step=1 / 24, rest_shape=rest_shape))
        res = [solver.step(u) for u in frames]
        assert all(r.converged for r in res)
        counts[rest_shape] = res[-1].inverted
    assert counts["rig"] == 0 and counts["rest"] > 0, counts
