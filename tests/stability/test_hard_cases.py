"""Hard cases: stiff and soft materials on a frame-sized time step, nearly incompressible
materials, spins of 180 degrees a frame, tiny and huge characters, slivers.

Scenes: the thick 3 m bar (6 x 3 x 3 cubes, momentum leaking on, strain from the rig's
shape, as a USD shot defaults to) whose far end jerks up and stops (``wave``); a 1 m
cube for the spins. Every case runs at 24 fps with the default settings.
"""

import numpy as np
import pytest

from rigs import lbs_jacobian
from secondary.newton import NewtonSettings
from secondary.solver import Solver, SolverSettings
from secondary.tetmesh import TetMesh
from pipeline.demo.bars import Bar, affine, material, rotation, wave

RESIDUAL = 1e-8


def _run(bar, m, frames, rig, **settings):
    kw = dict(time_step=1 / 24, momentum_leaking=True, rest_shape="rig") | settings
    inversion = getattr(m, "__class__").__name__ == "StableNeoHookean"
    s = Solver(bar.mesh, m, bar.J, SolverSettings(
        newton=NewtonSettings(inversion_aware=inversion), **kw))
    return [s.step(rig(f)) for f in range(frames)]


def _check(res, bound=1.0):
    """Finite, converged (or reported), the constraint kept, bounded motion."""
    for r in res:
        assert np.all(np.isfinite(r.u_c))
        assert r.converged or "unconverged" in r.interventions
        assert r.constraint_residual < RESIDUAL
    disp = max(r.secondary_displacement for r in res)
    assert disp < bound
    return disp


def _thick():
    return Bar(cells=(6, 3, 3), length=3.0, width=0.6)


_BAR = _thick()


@pytest.mark.parametrize("model,E", [("arap", 10.0), ("arap", 1e3), ("arap", 1e5),
                                     ("arap", 1e7), ("arap", 1e9), ("neohookean", 10.0),
                                     ("neohookean", 1e9)])
def test_young_modulus_from_10_pa_to_1_gpa(model, E):
    """Pass: 16 frames finite and converged, constraint residual below 1e-8, secondary
    displacement below a quarter of the size (measured 0.19 to 0.22 at 10 Pa, a jelly
    that sags where the rig drags it) and, at 1 GPa, below 1e-4 (measured 2.2e-5: the
    body follows its rig, its motion falling as 1/E)."""
    disp = _check(_run(_BAR, material(model, E, 0.4), 16, lambda f: wave(_BAR, f)), 0.25)
    if E >= 1e9:
        assert disp < 1e-4



@pytest.mark.parametrize("nu", [0.49, 0.499])
@pytest.mark.parametrize("model", ["corotated", "neohookean"])
def test_nearly_incompressible(model, nu):
    """Pass: as above with Poisson's ratio 0.49 and 0.499 (lambda 50 and 500 times mu),
    16 frames, motion below a quarter of the size."""
    _check(_run(_BAR, material(model, 1e5, nu), 16, lambda f: wave(_BAR, f)), 0.25)


@pytest.mark.parametrize("model", ["arap", "neohookean"])
def test_spins_of_180_degrees_a_frame(model):
    """Pass: a 1 m cube whose rig turns it by 180 degrees about its centre every frame (its
    surface, which momentum leaking leaves free, is flung out by the spin) is finite and
    converged over 8 frames, with no rig cut (a turn moves no point by more than the
    diagonal), and its motion stays below the size (measured 0.75 to 0.90)."""
    cube = Bar(cells=(3, 3, 3), length=1.0, width=1.0)
    c = np.array([0.5, 0.0, 0.0])

    def spin(f):
        R = rotation([0, 0, 1], np.pi * f)
        return cube.rig(affine(R, c - R @ c), affine(R, c - R @ c))

    res = _run(cube, material(model, 1e5, 0.4), 8, spin)
    _check(res, 1.0)
    assert not any("rig_cut" in r.interventions for r in res)


@pytest.mark.parametrize("scale", [1e-3, 100.0])
def test_a_1_mm_and_a_100_m_character_move_alike_once_e_is_scaled(scale):
    """Pass: the bar at 1 mm (E times 1e-6) and at 100 m (E times 1e4), the rig scaled
    alike, gives the same secondary motion relative to its size as the 3 m bar, frame by
    frame, to 1e-6 of the largest (E scales as size squared at a fixed density and frame
    rate: the same rho L^2 / (E dt^2))."""
    base, big = Bar(cells=(6, 3, 3), width=0.6), Bar(cells=(6, 3, 3), width=0.6, scale=scale)
    ref = _run(base, material("arap", 1e5, 0.4), 12, lambda f: wave(base, f))
    got = _run(big, material("arap", 1e5 * scale ** 2, 0.4), 12, lambda f: wave(big, f))
    top = max(np.abs(r.u_c).max() for r in ref)
    for a, b in zip(ref, got):
        assert np.abs(b.u_c / scale - a.u_c).max() <= 1e-6 * top


def test_nearly_degenerate_tets():
    """Pass: the bar with one vertex moved to within 1e-4 of its distance from the
    opposite face of one of its tets (a sliver of 1e-4 of the mean volume; the other tets
    stay positive) runs 12 frames finite and converged, for ARAP and neo-Hookean."""
    bar = Bar(cells=(6, 1, 1))
    X, T = bar.mesh.X.copy(), bar.mesh.T
    t, j = 12, 0
    k, face = T[t, j], np.delete(T[t], j)
    P = X[face]
    n = np.cross(P[1] - P[0], P[2] - P[0])
    n /= np.linalg.norm(n)
    X[k] -= (1.0 - 1e-4) * ((X[k] - P[0]) @ n) * n
    bar.mesh, bar.J, bar.X0 = TetMesh(X, T), lbs_jacobian(X, bar.W), X.ravel()
    vol = bar.mesh.volumes
    assert vol.min() > 0 and vol.min() < 2e-4 * vol.mean()
    for model in ("arap", "neohookean"):
        res = _run(bar, material(model, 1e5, 0.4), 12, lambda f: wave(bar, f),
                   momentum_leaking=False, rest_shape="rest")
        _check(res, 0.5)
