"""Elements the rig collapses (a joint scaled to zero, a common rigging trick): finite
Hessians and frames that go on, never a traceback.

Scene: the 3 m bar with three handles whose middle handle owns the middle third alone;
its linear part is scaled to 0 (those tets collapse to a point), then restored.
"""

import numpy as np
import pytest

from secondary.materials import ARAP, FixedCorotated, StableNeoHookean
from secondary.newton import NewtonSettings
from secondary.solver import Solver, SolverSettings
from pipeline.demo.bars import Bar, affine, material


def _collapse(bar, f):
    """Frames 0-3: the middle handle's linear part is 0 (its elements collapse onto the
    bar's centre); from frame 4: half size; from frame 8: restored."""
    s = 0.0 if f < 4 else (0.5 if f < 8 else 1.0)
    centre = np.array([bar.length / 2, 0.0, 0.0])
    mid = affine(s * np.eye(3), (1.0 - s) * centre)
    return bar.rig(affine(), mid, affine())


@pytest.mark.parametrize("rest_shape", ["rest", "rig"])
@pytest.mark.parametrize("model", ["arap", "corotated", "neohookean"])
def test_a_joint_scaled_to_zero_is_simulated_without_a_traceback(model, rest_shape):
    """Pass: 12 frames with the middle third collapsed to a point, then half size, then
    restored: no exception, every u_c finite, the constraint residual below 1e-8 and
    every frame converged (or reported: a warning and an intervention). Before, ARAP and
    corotated raised ``LinAlgError`` at frame 0 in both rest shapes."""
    bar = Bar(cells=(9, 1, 1), handles=3)
    m = material(model, 1e5, 0.4)
    s = Solver(bar.mesh, m, bar.J, SolverSettings(
        time_step=1 / 24, rest_shape=rest_shape,
        newton=NewtonSettings(inversion_aware=model == "neohookean")))
    for f in range(12):
        r = s.step(_collapse(bar, f))
        assert np.all(np.isfinite(r.u_c))
        assert r.constraint_residual < 1e-8
        assert r.converged or ("unconverged" in r.interventions and r.warnings)
    if rest_shape == "rig":
        assert s.potential.flattened == 0  # restored by the last frame


@pytest.mark.parametrize("material_", [ARAP(k=1e5), FixedCorotated(mu=4e4, lam=1e5),
                                       StableNeoHookean(mu=4e4, lam=1e5)],
                         ids=["arap", "corotated", "neohookean"])
def test_exact_hessians_are_finite_where_the_deformation_collapses(material_):
    """Pass: the exact and projected Hessians of F = 0, a rank-1 F and a rank-2 F (two
    singular values summing to 0: where ARAP's rotation is not differentiable) are
    finite, symmetric, and the projected ones positive semi-definite."""
    F = np.zeros((4, 3, 3))
    F[1] = np.outer([1.0, 2.0, 0.5], [0.3, -1.0, 2.0])
    F[2] = np.diag([1.0, 0.0, 0.0])
    F[3] = np.diag([1.2, 0.7, -0.7])
    for project in (False, True):
        H = material_.hessian(F, project=project)
        assert np.all(np.isfinite(H)), project
        assert np.allclose(H, np.swapaxes(H, 1, 2))
        if project:
            assert np.linalg.eigvalsh(H).min() >= -1e-8 * np.abs(H).max()
    assert np.all(np.isfinite(material_.gradient(F)))
    assert np.all(np.isfinite(material_.energy(F)))
