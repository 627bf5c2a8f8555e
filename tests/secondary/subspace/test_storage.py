"""Saving and loading subspaces (never trusting the file), and the render map."""

import numpy as np
import pytest
import scipy.sparse as sp

from secondary import ARAP, SolverSettings
from secondary.subspace import ReducedSolver, SubspaceSpec, build_subspace
from secondary.subspace.render_map import RenderMap
from secondary.subspace.storage import SubspaceCacheError, load_subspace, save_subspace
from tests.secondary.subspace.helpers import bar, wave

SETTINGS = SolverSettings(time_step=1 / 24)


@pytest.fixture(scope="module")
def built():
    mesh, J = bar(4, 2, 2)
    return mesh, J, {kind: build_subspace(mesh, J, SETTINGS, SubspaceSpec(type=kind, modes=6,
                                                                        clusters=9),
                                          ARAP(k=1e4))
                     for kind in ("skinning_eigenmodes", "linear_modes")}


@pytest.mark.parametrize("kind", ["skinning_eigenmodes", "linear_modes"])
def test_round_trip_gives_the_same_subspace_and_frames(built, tmp_path, kind):
    mesh, J, subs = built
    sub = subs[kind]
    path = save_subspace(sub, tmp_path / "s.npz", key="abc123")
    back = load_subspace(path, "abc123", mesh)
    for name in ("Y", "B", "eigenvalues", "weights", "labels"):
        a, b = getattr(sub, name), getattr(back, name)
        assert (a is None and b is None) or np.array_equal(a, b)
    assert back.spec == sub.spec and back.key == "abc123"
    method = "local_global" if kind == "skinning_eigenmodes" else "newton"
    from secondary.subspace import ReducedSettings

    rs = ReducedSettings(method=method,
                         cubature="clusters" if kind == "skinning_eigenmodes" else "all_tets")
    runs = []
    for s in (sub, back):
        solver = ReducedSolver(mesh, ARAP(k=1e4), J, SETTINGS, s, rs)
        runs.append([solver.step(u).u_c for u, _ in wave(mesh, J, frames=6)])
    assert np.array_equal(np.array(runs[0]), np.array(runs[1]))


def test_wrong_key_or_mesh_is_refused(built, tmp_path):
    mesh, J, subs = built
    path = save_subspace(subs["skinning_eigenmodes"], tmp_path / "s.npz", key="one")
    with pytest.raises(SubspaceCacheError, match="key 'one'"):
        load_subspace(path, "two")
    other, _ = bar(5, 2, 2)
    with pytest.raises(SubspaceCacheError, match="vertices"):
        load_subspace(path, "one", other)
    with pytest.raises(SubspaceCacheError, match="no such file"):
        load_subspace(tmp_path / "missing.npz", "one")


def test_truncated_or_corrupt_files_are_refused(built, tmp_path):
    _, _, subs = built
    path = save_subspace(subs["skinning_eigenmodes"], tmp_path / "s.npz", key="k")
    data = path.read_bytes()
    cases = {
        "truncated": data[: len(data) // 2],
        "empty": b"",
        "not a zip": b"hello, not a subspace" * 10,
    }
    # flip bytes in the middle of the stored arrays (past the zip headers)
    flipped = bytearray(data)
    for i in range(len(data) // 3, len(data) // 3 + 64):
        flipped[i] ^= 0xFF
    cases["flipped bytes"] = bytes(flipped)
    for name, blob in cases.items():
        bad = tmp_path / f"{name.replace(' ', '_')}.npz"
        bad.write_bytes(blob)
        with pytest.raises(SubspaceCacheError) as err:
            load_subspace(bad, "k")
        assert str(bad) in str(err.value) and "rebuild" in str(err.value), name


def test_consistent_arrays_with_a_forged_digest_are_still_checked(built, tmp_path):
    """A file whose arrays do not fit together is refused even when its digest matches."""
    _, _, subs = built
    sub = subs["skinning_eigenmodes"]
    from dataclasses import replace

    forged = replace(sub, labels=sub.labels[:-1])  # one tet short
    path = save_subspace(forged, tmp_path / "f.npz", key="k")
    with pytest.raises(SubspaceCacheError, match="labels"):
        load_subspace(path, "k")


@pytest.mark.parametrize("kind", ["skinning_eigenmodes", "linear_modes"])
def test_render_map_is_the_embedding_of_the_displacement(built, kind):
    mesh, _, subs = built
    sub = subs[kind]
    rng = np.random.default_rng(3)
    E = sp.random(40, mesh.n_vertices, density=0.1, random_state=4, format="csr")
    z = rng.standard_normal(sub.dim)
    expected = E @ sub.displacement(z).reshape(-1, 3)
    exact = RenderMap(sub, E, dtype=np.float64)(z)
    assert exact.dtype == np.float64 and np.allclose(exact, expected, rtol=1e-12, atol=1e-14)
    fast = RenderMap(sub, E)(z)
    assert fast.dtype == np.float32
    assert np.abs(fast - expected).max() < 1e-5 * np.abs(expected).max()
