"""The fast path's frames (secondary.subspace.fast_frames) against the reduced solver's own
full-space route, and the compiled kernels it runs on (the local-global loop, the
inverted-element pass) against their numpy definitions."""

import numpy as np
import pytest
import scipy.sparse as sp

from secondary import ARAP, SolverSettings
from secondary.elastic import inverted_elements
from secondary.kernels import use_kernels
from secondary.solver import SimulationError
from secondary.subspace import (RenderMap, ReducedSettings, ReducedSolver, SubspaceSpec,
                                build_subspace)
from secondary.subspace.fast_frames import FastFrames, sample_vertices
from tests.conftest import box_tets
from tests.secondary.subspace.helpers import bar, wave

pytest.importorskip("numba")

#: compiled against numpy, in body sizes: both iterate to TOL, so they agree to about it
PATH_TOL = 1e-8
TOL = 1e-11
#: float32 render map against the float64 product (relative to the largest displacement)
MAP_TOL = 1e-5


@pytest.fixture(autouse=True)
def _kernels_back():
    yield
    use_kernels("auto")


def _problem(rest_shape="rest", damping=0.0, gap=True, **reduced):
    mesh, J = bar(6, 2, 2)
    material = ARAP(k=4e4)
    settings = SolverSettings(time_step=1 / 24, rest_shape=rest_shape,
                              stiffness_damping=damping)
    sub = build_subspace(mesh, J, settings, SubspaceSpec(modes=6, clusters=10), material)
    options = {"tolerance": TOL, "max_iterations": 2000} | reduced
    return mesh, J, material, settings, sub, ReducedSettings(gap_correction=gap, **options)


def _run(kernels, rest_shape="rest", damping=0.0, gap=True, frames=12, **reduced):
    use_kernels(kernels)
    mesh, J, material, settings, sub, red = _problem(rest_shape, damping, gap, **reduced)
    solver = ReducedSolver(mesh, material, J, settings, sub, red)
    motion = wave(mesh, J, frames=frames, bulge=0.0 if rest_shape == "rest" else 0.5)
    solver.reset(rig_params=motion[0][1])
    out = []
    for u_r, p in motion:
        f = solver.advance(u_r if rest_shape == "rig" else None,
                           None if rest_shape == "rig" else p)
        out.append((f.z, f.iterations))
    return np.array([z for z, _ in out]), [k for _, k in out], mesh.diameter


@pytest.mark.parametrize("rest_shape,damping,gap", [
    ("rest", 0.0, True), ("rest", 0.0, False), ("rest", 0.01, True), ("rest", 0.01, False),
    ("rig", 0.0, True), ("rig", 0.01, False)])
def test_the_compiled_local_global_loop_gives_the_numpy_frames(rest_shape, damping, gap):
    za, ka, size = _run("numpy", rest_shape, damping, gap)
    zb, kb, _ = _run("numba", rest_shape, damping, gap)
    assert np.max(np.abs(za)) > 1e-4 * size  # it moves
    assert np.max(np.abs(za - zb)) <= PATH_TOL * size
    assert abs(sum(ka) - sum(kb)) <= len(ka)  # the same iterations, give or take round-off



#: the single-precision loop (system and cluster matrix in float32) against numpy's
#: float64 frames, in body sizes: float32's rounding (6e-8) of entries of size ~1
SINGLE_TOL = 1e-5


@pytest.mark.parametrize("gap", [True, False])
def test_the_single_precision_loop_gives_the_numpy_frames(monkeypatch, gap):
    """Past ``SYSTEM_SINGLE_ABOVE`` rows the compiled loop reads the system's inverse and
    the cluster matrix in float32 (forced here on a small problem): its frames stay
    within float32's rounding of the float64 ones, in as many iterations."""
    import secondary.subspace.reduced_energy as reduced_energy

    za, ka, size = _run("numpy", gap=gap, tolerance=1e-7)
    monkeypatch.setattr(reduced_energy, "SYSTEM_SINGLE_ABOVE", 0)
    seen = []
    kernel_arguments = reduced_energy.ClusteredEnergy.kernel_arguments

    def spy(self):
        args = kernel_arguments(self)
        seen.append((args[0].dtype, args[5].dtype))
        return args

    monkeypatch.setattr(reduced_energy.ClusteredEnergy, "kernel_arguments", spy)
    zb, kb, _ = _run("numba", gap=gap, tolerance=1e-7)
    assert seen and all(d == (np.float32, np.float32) for d in seen)
    assert np.max(np.abs(za)) > 1e-4 * size
    assert np.max(np.abs(za - zb)) <= SINGLE_TOL * size
    assert abs(sum(ka) - sum(kb)) <= len(ka)

@pytest.mark.parametrize("reduced", [{"iterations": 4}, {"acceleration": 0},
                                     {"acceleration": 2, "tolerance": 1e-6}])
def test_the_compiled_loop_keeps_the_iteration_policy(reduced):
    za, ka, size = _run("numpy", **reduced)
    zb, kb, _ = _run("numba", **reduced)
    if "iterations" in reduced:
        assert ka == kb == [4] * len(ka)
    assert np.max(np.abs(za - zb)) <= max(PATH_TOL, reduced.get("tolerance", 0)) * size * 10


def test_fast_frames_equal_the_solvers_full_space_route():
    mesh, J, material, settings, sub, red = _problem()
    E = sp.random(40, mesh.n_vertices, density=0.1, random_state=0, format="csr")
    a = ReducedSolver(mesh, material, J, settings, sub, red)
    b = ReducedSolver(mesh, material, J, settings, sub, red)
    fast = FastFrames(b, E, render_size=2.0, inversion_every=3)
    motion = wave(mesh, J)
    a.reset(rig_params=motion[0][1])
    b.reset(rig_params=motion[0][1])
    for i, (u_r, p) in enumerate(motion):
        if i:
            assert fast.rig_jump(rig_params=p) == pytest.approx(a.rig_jump(u_r), rel=1e-12)
        ra = a.step(rig_params=p)
        rb, D, disp = fast.step(rig_params=p)
        assert rb.u_c is None and np.array_equal(ra.z, rb.z)
        want = (E @ ra.u_c.reshape(-1, 3))
        assert np.max(np.abs(D - want)) <= MAP_TOL * np.max(np.abs(want))
        assert disp == pytest.approx(np.max(np.linalg.norm(want, axis=1)) / 2.0, rel=1e-5)
        assert rb.constraint_residual == ra.constraint_residual
        assert rb.iterations == ra.iterations and rb.converged == ra.converged
        # inverted elements on every third frame only, as the full route counts them
        assert rb.inverted == (ra.inverted if (i + 1) % 3 == 0 else None)


def test_the_guard_stops_a_blow_up_and_the_last_frame_is_counted():
    mesh, J, material, settings, sub, red = _problem()
    small = SolverSettings(time_step=1 / 24, max_displacement=1e-6)
    solver = ReducedSolver(mesh, material, J, small, sub, red)
    fast = FastFrames(solver, sp.identity(mesh.n_vertices, format="csr"), render_size=1.0)
    motion = wave(mesh, J)
    solver.reset(rig_params=motion[0][1])
    res, _, _ = fast.step(rig_params=motion[0][1], count_inverted=True)
    assert res.inverted == 0  # counted where asked, though not a tenth frame
    with pytest.raises(SimulationError, match="larger than the body"):
        for _, p in motion[1:]:
            fast.step(rig_params=p)


def test_the_rig_cut_test_reads_point_caches_at_the_samples_too():
    mesh, J, material, settings, sub, red = _problem()
    solver = ReducedSolver(mesh, material, J, settings, sub, red)
    fast = FastFrames(solver, sp.identity(mesh.n_vertices, format="csr"), render_size=1.0,
                      samples=mesh.n_vertices)  # every vertex: the exact jump
    motion = wave(mesh, J, bulge=0.3)
    solver.reset(motion[0][0])
    for u_r, _ in motion[1:]:
        assert fast.rig_jump(u_r=u_r) == pytest.approx(solver.rig_jump(u_r), rel=1e-12)
        fast.step(u_r=u_r)


def test_sample_vertices_spread_over_the_body_deterministically():
    X, _ = box_tets(8, 8, 8)
    a, b = sample_vertices(X, 30), sample_vertices(X, 30)
    assert np.array_equal(a, b) and len(set(a)) == 30
    def covering(idx):  # the farthest any vertex is from a sample
        return np.max(np.min(np.linalg.norm(X[:, None] - X[idx][None], axis=2), axis=1))

    random = np.random.default_rng(0).choice(len(X), 30, replace=False)
    assert covering(a) <= 0.4 < covering(random)  # spread over the unit cube
    assert len(sample_vertices(X[:5], 30)) == 5


@pytest.mark.parametrize("scale", [0.01, 0.1, 0.4])
def test_the_compiled_inverted_count_is_numpys(scale):
    from secondary import TetMesh

    X, T = box_tets(6, 5, 4)
    mesh = TetMesh(X, T)
    rng = np.random.default_rng(1)
    x = X + scale * rng.standard_normal(X.shape)
    ref = X + 0.5 * scale * rng.standard_normal(X.shape)
    ref[T[:20, 1]] = ref[T[:20, 0]]  # references that flatten some tets
    counts = {}
    for k in ("numpy", "numba"):
        use_kernels(k)
        counts[k] = (inverted_elements(mesh, x.ravel()),
                     inverted_elements(mesh, x.ravel(), ref.ravel()))
    assert len(counts["numpy"][0]) > 0 or scale < 0.05  # the larger ones invert tets
    for a, b in zip(counts["numpy"], counts["numba"]):
        assert np.array_equal(a, b)


def test_render_map_of_the_fast_path_is_float32():
    mesh, J, material, settings, sub, red = _problem()
    m = RenderMap(sub, sp.identity(mesh.n_vertices, format="csr"))
    assert m.matrix.dtype == np.float32 and m(np.ones(sub.dim)).dtype == np.float32
